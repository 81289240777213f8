#!/usr/bin/env python3
"""fpc's LeRobot reading against LeRobot's own, on the same episodes (video decode included).

  make G1 OUT         writes a LeRobot v3.0 dataset with lerobot's own writer from the G1 dataset in
                      ../shared/data/lerobot (3 episodes, 1093 frames, 640x480), with 7-value actions
                      made as tests/lerobot_test.py makes them (the right arm's joint deltas and the
                      right hand's closure), AV1 as LeRobot encodes it
  iterate DIR         every frame through LeRobotDataset (pyav backend), as a training loader reads them

Both run on .venv's python (lerobot 0.4.2, requirements.txt):
  .venv/bin/python bench/lerobot_read.py make ../shared/data/lerobot/g1_policy_train /tmp/g1_7d_v30
  .venv/bin/python bench/lerobot_read.py iterate /tmp/g1_7d_v30
  build/fpc gen-data --lerobot /tmp/g1_7d_v30 --spec lerobot --camera cam_high --out /tmp/g1_failure

Time `iterate` against `fpc gen-data --lerobot DIR --spec lerobot --camera cam_high --out OUT`
(which decodes every frame of every episode too) side by side, e.g. with /usr/bin/time -v or a
paired timer. Figures in docs/manual/data.md."""
import os
import sys


def make(src, out):
    import av
    import json
    import numpy as np
    import pyarrow.parquet as pq
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    info = json.load(open(os.path.join(src, "meta", "info.json")))
    cam = "observation.images.cam_high"
    features = {cam: {"dtype": "video", "shape": (480, 640, 3), "names": ["height", "width", "channels"]},
                "observation.state": {"dtype": "float32", "shape": (26,), "names": None},
                "action": {"dtype": "float32", "shape": (7,), "names": None}}
    ds = LeRobotDataset.create(repo_id="fpc/g1_7d", fps=info["fps"], root=out, features=features,
                               robot_type="g1", use_videos=True, image_writer_threads=0)
    for ep in (1, 2, 4):
        t = pq.read_table(os.path.join(src, "data", "chunk-000", f"episode_{ep:06d}.parquet")).to_pylist()
        with av.open(os.path.join(src, "videos", "chunk-000", cam, f"episode_{ep:06d}.mp4")) as c:
            frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        s = np.array([row["observation.state"] for row in t], np.float32)
        arm = np.diff(s[:, 7:13], axis=0, append=s[-1:, 7:13])
        closed = (s[:, 20:26].mean(axis=1) < 0.5).astype(np.float32)
        actions = np.concatenate([arm, closed[:, None]], axis=1)
        for k, img in enumerate(frames):
            ds.add_frame({cam: img, "observation.state": s[k], "action": actions[k],
                          "task": "Pick up the yellow bottle on the table."})
        ds.save_episode()
    ds.finalize()


def iterate(root):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    ds = LeRobotDataset("fpc/g1_7d", root=root, video_backend="pyav")
    n = 0
    for i in range(len(ds)):
        item = ds[i]
        n += int(item["observation.images.cam_high"].shape[0] == 3)
    print(f"{n} frames")


if __name__ == "__main__":
    {"make": lambda: make(sys.argv[2], sys.argv[3]), "iterate": lambda: iterate(sys.argv[2])}[sys.argv[1]]()
