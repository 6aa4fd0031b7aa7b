"""Animation: links drawn to scale, head first, frame count of the written GIF."""

import json
import math
import shutil

import numpy as np
import pytest

from snakeocp.animation import animate, can_write, draw_frame, frame_indices, save_animation
from snakeocp.geometry import head_position, link_segments
from snakeocp.gaits import Gait
from snakeocp.models import make_model
from snakeocp.scenarios import PAPER_AMPLITUDE
from snakeocp.simulate import simulate


@pytest.fixture(scope="module")
def short_runs():
    """Both models, straight lateral undulation at the paper's gait, 0-12 s."""
    out = {}
    for name in ("complex", "control-oriented"):
        gait = Gait("lateral", PAPER_AMPLITUDE[name], math.radians(120), math.radians(40))
        out[name] = simulate(make_model(name, None), gait, timepts=np.arange(0, 12.01, 0.1),
                             rtol=1e-6, atol=1e-6)
    return out


def test_complex_links_have_length_2l_and_meet_at_the_joints(short_runs):
    tr = short_runs["complex"]
    seg = link_segments(tr)
    l = tr.params[list(tr.param_names).index("half_length")]
    assert np.allclose(np.linalg.norm(seg[:, :, 1] - seg[:, :, 0], axis=-1), 2 * l)
    # the head end of link i is the tail end of link i+1 (revolute joints)
    assert np.max(np.abs(seg[:, 1:, 0] - seg[:, :-1, 1])) < 1e-9
    # the drawn links' centroid is the model's CM (equal masses)
    assert np.allclose(seg.mean(axis=(1, 2)), tr.cm_position, atol=1e-9)


def test_control_oriented_links_are_full_length_along_the_heading(short_runs):
    tr = short_runs["control-oriented"]
    seg = link_segments(tr)
    L = tr.params[list(tr.param_names).index("link_length")]
    d = seg[:, :, 1] - seg[:, :, 0]
    assert np.allclose(np.linalg.norm(d, axis=-1), L)
    ang = np.arctan2(d[..., 1], d[..., 0])
    assert np.allclose(ang, tr.heading[:, None], atol=1e-9)


@pytest.mark.parametrize("name", ["complex", "control-oriented"])
def test_the_robot_swims_head_first(short_runs, name):
    tr = short_runs[name]
    ahead = head_position(tr) - tr.cm_position
    m = tr.t > 4.0                          # past the start-up transient
    cos = (np.sum(ahead[m] * tr.cm_velocity[m], axis=1) /
           np.linalg.norm(ahead[m], axis=1) / np.linalg.norm(tr.cm_velocity[m], axis=1))
    assert np.all(cos > 0.9)


def test_frame_indices_spacing_and_errors():
    t = np.arange(0, 10.001, 0.05)
    idx = frame_indices(t, fps=10, speedup=5, t_start=2, t_end=6)
    assert np.allclose(t[idx], np.arange(2, 6.001, 0.5))
    with pytest.raises(ValueError, match="fps"):
        frame_indices(t, fps=0, speedup=1)
    with pytest.raises(ValueError, match="t_start and t_end"):
        frame_indices(t, fps=10, speedup=1, t_start=5, t_end=20)


def test_gif_written_with_the_expected_number_of_frames(short_runs, tmp_path):
    from PIL import Image
    import matplotlib.pyplot as plt

    trajs = [short_runs["complex"], short_runs["control-oriented"]]
    fig, anim = animate(trajs, fps=5, speedup=2.0, t_start=0.0, t_end=2.0, dpi=40)
    assert len(anim.frame_times) == 6                     # 2 s / (2/5 s) + 1
    path = save_animation(fig, anim, tmp_path / "run.gif", fps=5)
    plt.close(fig)
    with Image.open(path) as im:
        assert im.n_frames == 6
        assert im.info["duration"] == pytest.approx(200, abs=1)     # ms per frame


def test_unsupported_formats_say_why(short_runs, tmp_path):
    import matplotlib.pyplot as plt

    fig, anim = animate(short_runs["complex"], fps=5, speedup=5, t_end=2.0, dpi=30)
    draw_frame(fig, anim, 0, tmp_path / "first.png")
    assert (tmp_path / "first.png").stat().st_size > 0
    with pytest.raises(ValueError, match=r"\.gif"):
        save_animation(fig, anim, tmp_path / "run.avi")
    if shutil.which("ffmpeg") is None:
        assert not can_write(".mp4")
        with pytest.raises(ValueError, match="ffmpeg"):
            save_animation(fig, anim, tmp_path / "run.mp4")
    plt.close(fig)


def test_animate_command_writes_gif_json_and_settings(tmp_path, capsys):
    from snakeocp.cli import main

    out = tmp_path / "a.gif"
    rc = main(["animate", "--model", "complex", "--t-final", "3", "--dt", "0.1",
               "--fps", "4", "--speedup", "1", "--dpi", "30", "--out", str(out),
               "--rtol", "1e-6", "--atol", "1e-6", "--json"])
    assert rc == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["frames"] == 13 and out.exists()
    assert (tmp_path / "a.gif.settings.toml").exists()


def test_animate_both_refuses_model_unit_options(capsys):
    from snakeocp.cli import main

    rc = main(["animate", "--both", "--scenario", "fig5", "--alpha", "0.3"])
    assert rc == 2
    assert "--alpha" in capsys.readouterr().err


def test_each_frame_draws_the_robot_at_that_time(short_runs):
    import matplotlib.pyplot as plt

    tr = short_runs["complex"]
    fig, anim = animate(tr, fps=5, speedup=2.0, t_end=6.0, view=2.0, title="run", dpi=30)
    ax = fig.axes[0]
    links = ax.collections[0]
    joints, trace, cm, head = ax.lines
    assert [ln.get_label() for ln in (trace, cm, head)] == ["CM trace", "CM", "head (link N)"]
    seg = link_segments(tr)
    for frame in (0, 7, len(anim.frame_times) - 1):
        anim.update_frame(frame)
        k = int(np.argmin(np.abs(tr.t - anim.frame_times[frame])))
        assert tr.t[k] == pytest.approx(anim.frame_times[frame])
        np.testing.assert_allclose(np.array(links.get_segments()), seg[k])
        assert len(joints.get_xdata()) == tr.link_x.shape[1] - 1
        np.testing.assert_allclose(head.get_xydata(), head_position(tr)[k:k + 1])
        np.testing.assert_allclose(cm.get_xydata(), tr.cm_position[k:k + 1])
        np.testing.assert_allclose(trace.get_xydata(), tr.cm_position[:k + 1])
        # the 2 m view follows the CM
        assert np.mean(ax.get_xlim()) == pytest.approx(tr.cm_position[k, 0])
        assert np.mean(ax.get_ylim()) == pytest.approx(tr.cm_position[k, 1])
        assert np.diff(ax.get_xlim())[0] == pytest.approx(2.0)
        assert fig.texts[0].get_text() == f"run   t = {anim.frame_times[frame]:7.2f} s"
    plt.close(fig)


def test_side_by_side_panels_and_the_whole_path_view(short_runs):
    import matplotlib.pyplot as plt

    from snakeocp.plotting import MODEL_STYLE

    trajs = [short_runs["complex"], short_runs["control-oriented"]]
    fig, anim = animate(trajs, fps=5, speedup=5.0, view=None, dpi=30)
    assert len(fig.axes) == 2
    for ax, tr in zip(fig.axes, trajs):
        assert ax.get_title() == MODEL_STYLE[tr.model]["label"]
        assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
        np.testing.assert_allclose(ax.collections[0].get_color()[0][:3],
                                   plt.matplotlib.colors.to_rgb(MODEL_STYLE[tr.model]["color"]))
        pts = link_segments(tr).reshape(-1, 2)
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        lims = (x0, x1, y0, y1)
        anim.update_frame(len(anim.frame_times) - 1)
        assert (ax.get_xlim(), ax.get_ylim()) == ((x0, x1), (y0, y1))    # fixed view
        assert x0 < pts[:, 0].min() and pts[:, 0].max() < x1, lims
        assert y0 < pts[:, 1].min() and pts[:, 1].max() < y1, lims
    plt.close(fig)
