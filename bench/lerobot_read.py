#!/usr/bin/env python3
"""fpc's LeRobot reading against LeRobot's own, on the same episodes (video decode included).

  make SRC_V21 OUT    (a python with lerobot) writes a LeRobot v3.0 dataset with lerobot's own writer
                      from a v2.1 dataset's frames and 7-value actions (tests/lerobot_test.py's 7-D copy
                      of the G1 dataset: 3 episodes, 1093 frames, 640x480), AV1 as LeRobot encodes it
  iterate DIR         (a python with lerobot) every frame through LeRobotDataset (pyav backend), as a
                      training loader reads them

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
        for row, img in zip(t, frames):
            ds.add_frame({cam: img, "observation.state": np.array(row["observation.state"], np.float32),
                          "action": np.array(row["action"], np.float32), "task": "Pick up the yellow bottle on the table."})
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
