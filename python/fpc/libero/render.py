"""fpc's fast drawing of LIBERO's cameras (--render-mode fast): MuJoCo's own renderer over a
physics-only env, in place of robosuite's offscreen renderer, which costs about three times as much.
"""
import time


# LIBERO's renders: robosuite's offscreen renderer draws each camera into a 640x480 buffer with 4x
# multisampling and the table's reflection, about 120 ms a camera on this VM's CPU. "fast" draws
# the same cameras with MuJoCo's own renderer at their size, without multisampling or reflections
# (about 40 ms a camera; pixels differ from LIBERO's by 2.7 of 255 on average), in LIBERO's
# orientation (upside down), with the collision geoms hidden as robosuite hides them.
RENDER_MODES = ("libero", "fast")
CAMERAS = {"agentview_image": "agentview", "robot0_eye_in_hand_image": "robot0_eye_in_hand"}


class FastRenderEnv:
    """A physics-only LIBERO env (ControlEnv) whose observations carry camera images drawn by
    mujoco.Renderer (see RENDER_MODES); `cameras` limits which (default both)."""

    def __init__(self, env, size, cameras=None):
        self.inner, self.size = env, size
        self.cameras = list(CAMERAS) if cameras is None else list(cameras)
        self.renderer, self.model = None, None
        self.render_s = 0.0  # seconds spent drawing since the last reset

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def _draw(self, obs):
        import mujoco
        t0 = time.perf_counter()
        model = self.inner.env.sim.model._model
        if self.renderer is None or model is not self.model:  # reset() rebuilds the model
            model.vis.quality.offsamples = 0
            self.renderer, self.model = mujoco.Renderer(model, self.size, self.size), model
            self.option = mujoco.MjvOption()
            self.option.geomgroup[0] = 0  # robosuite: collision meshes hidden, visual ones shown
        data = self.inner.env.sim.data._data
        for key in self.cameras:
            self.renderer.update_scene(data, camera=CAMERAS[key], scene_option=self.option)
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            obs[key] = self.renderer.render()[::-1].copy()  # LIBERO's orientation
        self.render_s += time.perf_counter() - t0
        return obs

    def reset(self):
        self.render_s = 0.0
        return self._draw(self.inner.reset())

    def set_init_state(self, state):
        return self._draw(self.inner.set_init_state(state))

    def step(self, action):
        obs, reward, done, info = self.inner.step(action)
        return self._draw(obs), reward, done, info

    def close(self):
        self.renderer = None
        self.inner.close()
