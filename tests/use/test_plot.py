"""`symctl plot`: every kind of picture renders headless to a PNG that decodes and is not blank."""

from __future__ import annotations

import re
import shutil
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from symctl.app.jobs import plot_job, synthesize_job
from symctl.cli.app import app
from symctl.errors import BadInput
from symctl.use.controller import load_controller
from symctl.use.plot import picture_path, plot_domain, plot_trajectories
from symctl.use.simulate import read_trajectories

from conftest import DECREASING2, PROBLEMS

pytest.importorskip("matplotlib")
from matplotlib.image import imread

runner = CliRunner()


def run(*args):
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    return result


def assert_picture(path):
    """The PNG decodes, has a real size, and shows more than a background."""
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    rgb = img[..., :3].reshape(-1, 3)
    assert float(rgb.std()) > 0.05
    r, g, b = (rgb * 255).astype(np.uint8).astype(np.uint32).T
    colours = np.unique(r << 16 | g << 8 | b)   # one integer per colour (axis=0 sorts slowly)
    assert len(colours) > 20
    non_white = (rgb < 0.95).any(axis=1).mean()
    assert non_white > 0.03
    return img


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("plot")
    case1 = root / "case1.ctl.h5"
    synthesize_job(PROBLEMS / "paper_case1.yaml", None, case1)
    (root / "dec2.yaml").write_text(DECREASING2)
    dec2 = root / "dec2.ctl.h5"
    synthesize_job(root / "dec2.yaml", None, dec2)
    traj = root / "traj.csv"
    r = run("simulate", case1, "-d", "overlapping", "--x0-random", "30", "--steps", "20",
            "--policy", "random", "-o", traj)
    assert r.exit_code == 0, r.output
    traj_json = root / "traj.json"
    assert run("simulate", case1, "-d", "centralized", "--x0-random", "5", "--steps", "10",
               "-o", traj_json).exit_code == 0
    return {"case1": case1, "dec2": dec2, "traj": traj, "traj_json": traj_json}


@pytest.mark.parametrize("args, kind", [
    (["-d", "overlapping", "--subsystem", "3"], "3-D voxels"),          # the paper's Fig. 3
    (["-d", "overlapping", "--subsystem", "3", "--style", "scatter"], "3-D scatter"),
    (["-d", "overlapping", "--subsystem", "3", "--slice", "T1=20.1"], "2-D heat map"),
    (["-d", "overlapping", "-k", "0", "--slice", "T4=21,T2=20.5"], "1-D intervals"),
    pytest.param(["-d", "centralized", "--slice", "T2=20.5"], "3-D voxels",   # 4-D to 3-D
                 marks=pytest.mark.slow),
    (["-d", "local", "--subsystem", "1"], "1-D intervals"),             # an empty domain
])
def test_domain_pictures(files, tmp_path, args, kind):
    out = tmp_path / "dom.png"
    r = run("plot", files["case1"], *args, "-o", out)
    assert r.exit_code == 0, r.output
    assert f"wrote {kind} picture {out}" in r.stdout
    assert_picture(out)


def test_two_states_give_a_heat_map(files, tmp_path):
    out = tmp_path / "dec2.png"
    r = run("plot", files["dec2"], "-d", "centralized", "-o", out)
    assert r.exit_code == 0, r.output
    assert "2-D heat map" in r.stdout and "20 of 20 cells" in r.stdout
    assert_picture(out)


@pytest.mark.parametrize("which", ["traj", "traj_json"])
def test_trajectory_pictures(files, tmp_path, which):
    out = tmp_path / "traj.png"
    r = run("plot", files[which], "-o", out)
    assert r.exit_code == 0, r.output
    assert "wrote trajectories picture" in r.stdout
    assert "0 violating" in r.stdout
    assert_picture(out)


def test_svg_and_default_names(files, tmp_path, monkeypatch):
    """A controller file and a trajectory file of one stem get distinct default pictures,
    and the command says which file it wrote."""
    monkeypatch.chdir(tmp_path)
    shutil.copy(files["case1"], tmp_path / "lin2.controller.h5")
    shutil.copy(files["traj"], tmp_path / "lin2.csv")
    r = run("plot", "lin2.controller.h5", "-d", "overlapping", "-k", "3", "--slice", "T3=21")
    assert r.exit_code == 0, r.output
    assert "picture lin2.overlapping.sub3.png" in r.output
    r = run("plot", "lin2.csv")
    assert r.exit_code == 0, r.output
    assert "picture lin2.png" in r.output
    assert {"lin2.overlapping.sub3.png", "lin2.png"} <= {p.name for p in tmp_path.iterdir()}
    r = run("plot", files["traj"], "-o", "t.svg")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "t.svg").read_text().lstrip().startswith("<?xml")


def test_no_command_writes_over_its_input(files, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copy(files["case1"], tmp_path / "c.h5")
    shutil.copy(PROBLEMS / "paper_case1.yaml", tmp_path / "p.yaml")
    before = (tmp_path / "p.yaml").read_bytes()
    for args in (["abstract", "p.yaml", "--cells", "3", "-o", "p.yaml"],
                 ["synthesize", "p.yaml", "--cells", "3", "-o", "./p.yaml"],
                 ["synthesize", "c.h5", "-o", "c.h5"]):
        r = run(*args)
        assert r.exit_code == 2, (args, r.output)
        assert "this is the input file" in r.output or "not an abstraction file" in r.output
    assert (tmp_path / "p.yaml").read_bytes() == before
    png = tmp_path / "same.png"
    png.write_bytes(b"not a trajectory")
    from symctl.files import refuse_inputs
    with pytest.raises(BadInput, match="this is the input file"):
        refuse_inputs(png, [tmp_path / "." / "same.png"])


def _figures(monkeypatch):
    """Capture every figure `symctl.use.plot` would save, instead of rendering it (to read
    its texts; test_domain_pictures renders and decodes the pictures)."""
    saved = []
    import symctl.use.plot as plot_module

    monkeypatch.setattr(plot_module, "_save", lambda fig, out: saved.append(fig))
    return saved


def _texts(fig):
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        out += [getattr(ax, "get_zlabel", lambda: "")()]
        legend = ax.get_legend()
        if legend is not None:
            out += [t.get_text() for t in legend.get_texts()] + [legend.get_title().get_text()]
    for legend in fig.legends:
        out += [t.get_text() for t in legend.get_texts()]
    return "\n".join(out)


def test_every_figure_says_what_it_shows(files, tmp_path, monkeypatch):
    saved = _figures(monkeypatch)
    ctl = load_controller(files["case1"], "overlapping")
    plot_domain(ctl, 3, tmp_path / "v.png")
    text = _texts(saved[-1])
    assert "|dom C*_3| = 871 of 1000 cells" in text          # the paper's sigma_4
    assert "red: T1 (observed)" in text and "blue: T4 (controlled)" in text   # RGB key
    plot_domain(ctl, 3, tmp_path / "h.png", {"T1": 20.1})
    text = _texts(saved[-1])
    assert "|dom C*_3| = 871 of 1000 cells" in text           # the whole domain, and
    assert "slice T1 in [20, 20.5]: 100 of 100 cells of the slice" in text   # the slice's
    traj = read_trajectories(files["traj"])
    plot_trajectories(traj, tmp_path / "t.png", max_runs=10)
    text = _texts(saved[-1])
    assert "30 of 30 runs stayed in X (10 of 30 runs drawn" in text
    assert "runs that stayed in X" in text and "safe interval X_i" in text    # a legend
    assert "step" in text and "T1" in [ax.get_ylabel() for ax in saved[-1].axes]


def test_plot_errors(files, tmp_path):
    out = tmp_path / "x.png"
    cases = [
        (["-d", "centralized"], "fix 1 of them with --slice"),
        (["-d", "overlapping", "-k", "9"], "has subsystems 0..3"),
        (["-d", "overlapping", "-k", "3", "--slice", "T2=20"], "not a modeled state"),
        (["-d", "overlapping", "-k", "3", "--slice", "T1=99"], "outside X_T1"),
        (["-d", "overlapping", "-k", "3", "--slice", "T1"], "not NAME=VALUE"),
        (["-d", "overlapping", "-k", "3", "--style", "cubes"], "--style 'cubes'"),
        (["-d", "overlapping", "-k", "0", "--slice", "T1=20,T2=20,T4=21"], "nothing left to draw"),
    ]
    for args, msg in cases:
        r = run("plot", files["case1"], *args, "-o", out)
        assert r.exit_code == 2, (args, r.output)
        assert msg in r.output, (args, r.output)
    r = run("plot", files["case1"], "-o", tmp_path / "x.gif")
    assert r.exit_code == 2 and "must end in .png, .svg or .pdf" in r.output
    r = run("plot", files["traj"], "--slice", "T1=20", "-o", out)
    assert r.exit_code == 2 and "apply to controller files" in r.output
    junk = tmp_path / "junk.csv"
    junk.write_text("1,2,3\n")
    r = run("plot", junk, "-o", out)
    assert r.exit_code == 2 and "not a trajectory file" in r.output
    assert not out.exists()


def test_the_picture_writer_owns_its_suffix(files, tmp_path, monkeypatch):
    """plot_domain / plot_trajectories refuse a wrong suffix before anything is drawn (even
    without matplotlib), with the message `symctl plot` prints."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    ctl = load_controller(files["case1"], "overlapping")
    traj = read_trajectories(files["traj"])
    for draw, out in ((lambda o: plot_domain(ctl, 3, o), tmp_path / "x.gif"),
                      (lambda o: plot_trajectories(traj, o), tmp_path / "x.jpg")):
        with pytest.raises(BadInput, match=re.escape(f"--output {out}: the picture must end in "
                                                     ".png, .svg or .pdf")):
            draw(out)
    assert list(tmp_path.iterdir()) == []
    assert picture_path(tmp_path / "a.PDF") == tmp_path / "a.PDF"


def test_plot_job_checks_before_loading(files, tmp_path, monkeypatch):
    def not_yet(*args, **kwargs):
        raise AssertionError("loaded before the options were checked")

    monkeypatch.setattr("symctl.use.controller.load_controller", not_yet)
    monkeypatch.setattr("symctl.use.simulate.read_trajectories", not_yet)
    for kwargs, message in (
            ({"output": tmp_path / "x.gif"}, "the picture must end in .png, .svg or .pdf"),
            ({"output": tmp_path}, f"--output {tmp_path}: the picture must end in"),
            ({"output": tmp_path / "x.png", "slices": "T1"}, "--slice: 'T1' is not NAME=VALUE"),
    ):
        with pytest.raises(BadInput, match=re.escape(message)):
            plot_job(files["case1"], **kwargs)
    with pytest.raises(BadInput, match="apply to controller files"):
        plot_job(files["traj"], tmp_path / "x.png", decomposition="overlapping")
    assert list(tmp_path.iterdir()) == []


def test_missing_matplotlib_is_a_clear_error(files, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)   # import matplotlib -> ImportError
    r = run("plot", files["case1"], "-d", "overlapping", "-k", "3", "-o", tmp_path / "x.png")
    assert r.exit_code == 2, r.output
    assert "pip install 'symctl[plot]'" in r.output


def test_help_has_an_example():
    r = run("plot", "--help")
    assert r.exit_code == 0 and "Example:" in r.stdout
