"""stlc.compile / stlc.load, Mission's attributes, diagnostics, dump_ir."""

import pathlib

import pytest

import stlc
from conftest import SPECS

SIMPLE = """
region goal = box([1, 1, 0], [2, 2, 1]);
agent a { start = [0, 0, 0.5]; }
mission eventually[0, 5s] (a in goal);
"""


def test_compile_gives_the_mission_shape():
    m = stlc.compile(SIMPLE)
    assert m.agents == ["a"]
    assert m.horizon == 5.0
    assert m.segments == 5
    assert m.samples == 101
    assert (m.dt, m.tau, m.k) == (0.05, 1.0, 50.0)
    assert m.regions == [
        {"name": "goal", "shape": "box", "lo": [1.0, 1.0, 0.0], "hi": [2.0, 2.0, 1.0]}
    ]
    assert m.workspace is None
    assert m.warnings == []
    assert m.path == "<string>"
    assert repr(m) == "Mission('<string>', agents=1, horizon=5.0, segments=5, samples=101)"


def test_load_sizes_the_fleet():
    m = stlc.load(SPECS / "reach_avoid.stl", agents=6)
    assert m.agents == [f"uav[{i}]" for i in range(1, 7)]
    assert m.workspace == ([-2.0, -2.0, 0.0], [2.0, 2.0, 2.0])
    assert stlc.load(str(SPECS / "reach_avoid.stl")).agents == [f"uav[{i}]" for i in range(1, 5)]


def test_errors_carry_every_diagnostic_and_render_as_the_cli(cli, tmp_path):
    src = "// c\nparam T = 8 s;\nagent a { start = [0, 0, 0]; }\nmission eventually[0, T] (a in G);\n"
    path = tmp_path / "bad.stl"
    path.write_text(src)
    with pytest.raises(stlc.CompileError) as info:
        stlc.load(path)
    e = info.value
    assert isinstance(e, stlc.Error) and isinstance(e, ValueError)
    codes = [(d.code, d.severity, d.line, d.column) for d in e.diagnostics]
    assert codes == [("stlc::syntax", "error", 2, 13), ("stlc::unknown-name", "error", 4, 32)]
    unknown = e.diagnostics[1]
    assert unknown.message == "unknown name `G`"
    assert unknown.label == "no region has this name"
    assert "unknown-name" in repr(unknown) and "line=4" in repr(unknown)
    r = cli("check", path, "--color", "never")
    assert r.returncode == 1
    assert str(e) == r.stderr.rstrip("\n")


def test_warnings_stay_on_the_mission(cli, tmp_path):
    src = "region g = box([0, 0, 0], [1, 0, 1]);\nagent a { start = [0.5, 0, 0.5]; }\nmission always[0, 1] (a in g);\n"
    m = stlc.compile(src)
    assert [w.code for w in m.warnings] == ["stlc::degenerate-box"]
    assert m.warnings[0].severity == "warning"
    path = tmp_path / "w.stl"
    path.write_text(src)
    r = cli("check", path, "--color", "never")
    assert str(stlc.load(path).warnings[0]) in r.stderr


def test_bad_arguments():
    with pytest.raises(ValueError, match="`agents` must be a whole number"):
        stlc.compile(SIMPLE, agents=0)
    with pytest.raises(stlc.CompileError) as info:
        stlc.compile(SIMPLE, agents=3)
    assert info.value.diagnostics[0].code == "stlc::agents-without-fleet"
    with pytest.raises(FileNotFoundError):
        stlc.load("/no/such/file.stl")
    with pytest.raises(TypeError):
        stlc.compile(b"mission true;")


def test_not_utf8(tmp_path):
    p = tmp_path / "latin1.stl"
    p.write_bytes(b"// caf\xe9\nmission true;\n")
    with pytest.raises(stlc.Error, match="not valid UTF-8"):
        stlc.load(p)


@pytest.mark.parametrize("spec", sorted(p.name for p in SPECS.glob("*.stl")))
def test_dump_ir_is_the_cli_output(cli, spec):
    path = SPECS / spec
    r = cli("dump-ir", path, check=True)
    assert stlc.load(path).dump_ir() == r.stdout
    r = cli("dump-ir", path, "--k", "80", "--smoothing", "under", check=True)
    assert stlc.load(path).dump_ir(k=80, smoothing="under") == r.stdout
    with pytest.raises(ValueError, match="smoothing"):
        stlc.load(path).dump_ir(smoothing="soft")
    with pytest.raises(ValueError, match="`k` must be a positive number"):
        stlc.load(path).dump_ir(k=float("nan"))


def test_help_explains_every_setting():
    doc = stlc.Mission.plan.__doc__
    for name in [
        "seed", "solver", "starts", "threads", "progress", "max_iter", "patience",
        "threshold", "alpha", "restarts", "improve", "finish", "k_steps", "polish", "central", "budget", "projection",
        "gamma", "k:", "smoothing", "groups", "block",
    ]:
        assert name in doc, name
    assert pathlib.Path(stlc.__file__).with_suffix(".pyi").exists()
