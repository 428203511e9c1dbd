"""Off-screen pictures and videos of trials and demonstrations (MuJoCo ``Renderer``).

``python -m lfd_nodes.eval.render BAG [--out FILE] [--fps 25]`` (what
``scripts/render.sh`` runs): replays a bag's recorded joint states and the
task objects' recorded places (ball-in-box: the ball, ``task/ball``; table
assembly: the leg being assembled, ``task/leg``; pouring: the arm carries the
bottle, the content is not drawn) into the rig's MuJoCo model, reset with the
bag's initial condition (``lfd_demo`` metadata), frame by frame, and writes an MP4 through imageio-ffmpeg when it is
installed, else an animated GIF through imageio, else numbered PNG frames
(matplotlib). The container's compliant mount is not recorded and is drawn
undeflected (its deflection is below a millimetre).

GL back-end: ``MUJOCO_GL`` must be chosen before mujoco is imported;
:func:`choose_gl` tries ``egl`` and falls back to ``osmesa`` (each in a
child process, so a failing back-end cannot take this one down) and reports
which worked.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

_PROBE = "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); r = mujoco.Renderer(m, 8, 8); r.render()"


def choose_gl() -> str:
    """Set ``MUJOCO_GL`` to the first back-end that renders (egl, osmesa); returns it."""
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    for backend in ("egl", "osmesa"):
        env = dict(os.environ, MUJOCO_GL=backend)
        try:
            ok = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=60).returncode == 0
        except subprocess.TimeoutExpired:
            ok = False
        if ok:
            os.environ["MUJOCO_GL"] = backend
            return backend
    raise RuntimeError("no MuJoCo off-screen GL back-end works here (tried MUJOCO_GL=egl and osmesa)")


#: Per rig: the body the camera looks at, the camera (distance m, azimuth deg, elevation deg),
#: and the recorded task topics that place the free bodies: topic -> (message kind, joint name;
#: ``{leg}`` is the trial's leg from its initial condition). Everything else follows from the
#: recorded joints (the table and the bottle ride on the arm).
RIG_VIEWS = {
    "ball_in_box": {"look_at": "container", "camera": (0.9, 135.0, -35.0),
                    "objects": {"/task/ball": ("point", "ball_joint")}},
    "table_assembly": {"look_at": "table", "camera": (2.2, 150.0, -25.0),
                       "objects": {"/task/leg": ("pose", "leg_{leg}_free")}},
    "pouring": {"look_at": "bottle", "camera": (1.5, 135.0, -20.0), "objects": {}},
}
DEFAULT_INITIAL = {"ball_in_box": {"position": 1}, "table_assembly": {"leg": 0}, "pouring": {}}


class SceneRenderer:
    """A rig's MuJoCo model with a free camera on its task object (:data:`RIG_VIEWS`)."""

    def __init__(self, width: int = 640, height: int = 480, *, rig: str = "ball_in_box",
                 initial_condition: dict | None = None):
        if rig not in RIG_VIEWS:
            raise ValueError(f"no view for rig {rig!r} (rigs: {sorted(RIG_VIEWS)})")
        if "mujoco" in sys.modules and not os.environ.get("MUJOCO_GL"):
            # MuJoCo fixes its GL back-end at import: without one chosen it would abort this process
            raise RuntimeError("MuJoCo was imported before an off-screen GL back-end was chosen: render in "
                               "a process of its own (scripts/render.sh, or MUJOCO_GL=egl set before the import)")
        choose_gl()
        import mujoco

        from lfd_nodes.sim import make_rig

        self._mj = mujoco
        self.rig_name = rig
        self.view = RIG_VIEWS[rig]
        self.initial_condition = dict(initial_condition or DEFAULT_INITIAL[rig])
        rig_params = {}
        if rig == "table_assembly":
            # the recorded (resolved) initial condition carries the arm's derived start joints "q",
            # which the table rig computes itself and does not take; the frames set the joints anyway
            self.initial_condition.pop("q", None)
        if rig == "pouring" and "bottle" in self.initial_condition:
            # the pouring rig records its bottle (a rig parameter, not an initial condition) with it
            rig_params = {"bottle": self.initial_condition.pop("bottle")}
        self.rig = make_rig(rig, **rig_params)
        self.rig.reset(self.initial_condition, 0)
        self.model, self.data = self.rig.model, self.rig.data
        self.renderer = mujoco.Renderer(self.model, height, width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        mujoco.mj_forward(self.model, self.data)
        self._look_at = int(self.model.body(self.view["look_at"]).id)
        self.camera.lookat[:] = self.data.xpos[self._look_at]
        self.camera.distance, self.camera.azimuth, self.camera.elevation = self.view["camera"]
        self._arm_adr = [int(self.model.joint(n).qposadr[0]) for n in self.rig.joint_names]
        leg = self.initial_condition.get("leg", 0)
        self._objects = {topic: (kind, int(self.model.joint(joint.format(leg=leg)).qposadr[0]))
                         for topic, (kind, joint) in self.view["objects"].items()}

    def frame(self, q=None, objects=None) -> np.ndarray:
        """One picture: arm joints ``q`` (the rig's joint order), and the free bodies at their
        recorded places: ``objects`` {topic: point (3,) or pose (7,) ``[x, y, z, qx, qy, qz, qw]``}."""
        d = self.data
        if q is not None:
            d.qpos[self._arm_adr] = q
        for topic, value in (objects or {}).items():
            if topic not in self._objects:
                continue
            kind, adr = self._objects[topic]
            v = np.asarray(value, dtype=float)
            if kind == "point":
                d.qpos[adr:adr + 3] = v
            else:                                   # free joint: position, then w x y z
                d.qpos[adr:adr + 7] = [*v[:3], v[6], *v[3:6]]
        self._mj.mj_forward(self.model, d)
        self.camera.lookat[:] = d.xpos[self._look_at]      # follow the task object (the table moves)
        self.renderer.update_scene(d, self.camera)
        return self.renderer.render().copy()


def scene_picture(path, initial_condition=None) -> Path:
    """A PNG of the scene at the start of a trial."""
    r = SceneRenderer()
    if initial_condition:
        r.rig.reset(initial_condition, 0)
    img = r.frame()
    _write_png(path, img)
    return Path(path)


def snapshots(items, path, *, width: int = 480, height: int = 360) -> Path:
    """One PNG of pictures side by side: ``items`` = [(bag, seconds from its start, title), ...]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(items), figsize=(4.2 * len(items), 3.4), squeeze=False)
    for ax, (bag, at_s, title) in zip(axes[0], items):
        times, qs, objects, rig, ic = bag_frames(bag, fps=25.0)
        i = int(np.clip(np.searchsorted(times, float(at_s)), 0, len(times) - 1))
        r = SceneRenderer(width, height, rig=rig, initial_condition=ic)
        ax.imshow(r.frame(qs[i], objects={k: v[i] for k, v in objects.items()}))
        ax.set_title(f"{title} (t = {times[i]:.1f} s)", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def _write_png(path, img):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(str(path), img)


def bag_frames(bag_path, fps: float = 25.0):
    """Per frame of a trial or demonstration bag, at ``fps``: ``(times s, q (F, J), objects
    {topic: (F, 3 or 7)}, rig, initial condition)``. The rig and the initial condition come from
    the bag's ``lfd_demo`` metadata (a bag without it is taken for ball-in-box, the first rig)."""
    import json

    from lfd_nodes.bag.reader import open_bag, read_joint_states

    bag = open_bag(bag_path)
    meta = bag.metadata.get("lfd_demo", {})
    rig = meta.get("rig", "ball_in_box")
    if rig not in RIG_VIEWS:
        raise ValueError(f"{bag_path}: rig {rig!r} has no view to render (rigs: {sorted(RIG_VIEWS)})")
    try:
        ic = json.loads(meta["initial_condition"]) if meta.get("initial_condition") else None
    except ValueError:
        raise ValueError(f"{bag_path}: its initial_condition metadata is not JSON") from None
    stamps, names, pos, _, _ = read_joint_states(bag_path, "/joint_states")
    if len(stamps) < 2:
        raise ValueError(f"{bag_path}: fewer than two /joint_states messages: nothing to render")
    t = np.arange(stamps[0], stamps[-1], int(1e9 / fps))
    iq = np.clip(np.searchsorted(stamps, t), 0, len(stamps) - 1)
    objects = {}
    for topic, (kind, _) in RIG_VIEWS[rig]["objects"].items():
        if topic.lstrip("/") not in {c.lstrip("/") for c in bag.topics}:
            unknown = "" if "rig" in meta else " (the bag has no lfd_demo metadata, so its rig is unknown: " \
                "taken for ball_in_box)"
            raise ValueError(f"{bag_path}: no {topic} messages: cannot place the {rig} task object{unknown}")
        ts, vals = [], []
        for m in bag.decoded([topic]):
            ts.append(m.log_time_ns)
            if kind == "point":
                vals.append((m.data.point.x, m.data.point.y, m.data.point.z))
            else:
                p, o = m.data.pose.position, m.data.pose.orientation
                vals.append((p.x, p.y, p.z, o.x, o.y, o.z, o.w))
        if not ts:
            raise ValueError(f"{bag_path}: no {topic} messages: cannot place the {rig} task object")
        i = np.clip(np.searchsorted(np.asarray(ts), t), 0, len(ts) - 1)
        objects[topic] = np.asarray(vals)[i]
    return (t - t[0]) * 1e-9, pos[iq], objects, rig, ic


def render_bag(bag_path, out=None, *, fps: float = 25.0, width: int = 480, height: int = 360) -> tuple[Path, str]:
    """Render a trial bag; returns (written path, format: "mp4" | "gif" | "png-frames")."""
    bag_path = Path(bag_path)
    times, qs, objects, rig, ic = bag_frames(bag_path, fps)
    r = SceneRenderer(width, height, rig=rig, initial_condition=ic)
    frames = [r.frame(q, objects={k: v[i] for k, v in objects.items()}) for i, q in enumerate(qs)]
    try:
        import imageio.v2 as imageio
    except ImportError:
        imageio = None
    if imageio is not None:
        try:
            import imageio_ffmpeg  # noqa: F401

            out = Path(out or bag_path.with_suffix(".mp4"))
            imageio.mimwrite(out, frames, fps=fps, codec="libx264", macro_block_size=8)
            return out, "mp4"
        except ImportError:
            out = Path(out or bag_path.with_suffix(".gif"))
            imageio.mimwrite(out, frames, duration=1.0 / fps)
            return out, "gif"
    folder = Path(out or bag_path.with_suffix(""))
    folder.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        _write_png(folder / f"frame_{i:05d}.png", f)
    return folder, "png-frames"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Render a trial or demonstration bag (any rig) to a video "
                                             "(off-screen MuJoCo).")
    ap.add_argument("bag", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--fps", type=float, default=25.0)
    a = ap.parse_args(argv)
    if not (a.fps > 0 and a.fps <= 1000):         # NaN fails both
        print(f"render: --fps must be a number of frames per second in (0, 1000], got {a.fps}", file=sys.stderr)
        return 2
    if a.out is not None:   # checked before the minutes of rendering (imageio failed only after them)
        if a.out.is_dir():
            print(f"render: --out {a.out} is a folder; name the video file, e.g. "
                  f"{a.out / a.bag.with_suffix('.mp4').name}", file=sys.stderr)
            return 2
        if not a.out.parent.is_dir():
            print(f"render: --out {a.out}: the folder {a.out.parent} does not exist", file=sys.stderr)
            return 2
    backend = choose_gl()
    from lfd_nodes.bag.errors import BagError

    try:
        path, fmt = render_bag(a.bag, a.out, fps=a.fps)
    except (ValueError, BagError) as e:  # the message names the bag and what is wrong or missing
        print(f"render: {e}", file=sys.stderr)
        return 1
    print(f"rendered {a.bag} -> {path} ({fmt}, MUJOCO_GL={backend})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
