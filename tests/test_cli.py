"""Every CLI command, headless: outputs written, user errors as one line with exit code 2."""

import json
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

from pcmpc.cli import main  # noqa: E402


def test_demo_writes_figures_and_metrics(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    for name in ("trajectory.png", "min_distance.png", "solve_time.png", "metrics.json"):
        assert (out / name).stat().st_size > 1000 or name == "metrics.json"
    m = json.loads((out / "metrics.json").read_text())
    assert m["reached"] is True and m["collisions"] == 0
    assert "A on the kinematic plant: reached" in capsys.readouterr().out


def test_scenarios_lists_the_builtins(capsys):
    assert main(["scenarios"]) == 0
    text = capsys.readouterr().out
    for name in ("A ", "B ", "C "):
        assert name in text
    assert "Impassable wall" in text


@pytest.mark.slow
def test_simulate_quadrotor_with_gif_and_overrides(tmp_path):
    out = tmp_path / "runs"
    rc = main(["simulate", "B", "--plant", "quadrotor", "--duration", "3", "--gif", "--out", str(out), "--lidar-noise", "0.01"])
    assert rc == 0
    run = out / "B_quadrotor"
    assert (run / "run.gif").stat().st_size > 1000
    m = json.loads((run / "metrics.json").read_text())
    assert m["duration_s"] == pytest.approx(3.0)


def test_simulate_a_world_file_with_start_and_goal(tmp_path):
    world = tmp_path / "w.yaml"
    world.write_text("obstacles:\n  - {type: cylinder, center: [2.0, 0.1], radius: 0.3}\n")
    rc = main(["simulate", str(world), "--start", "0", "0", "1", "--goal", "4", "0", "1", "--out", str(tmp_path), "--no-plots"])
    assert rc == 0
    m = json.loads((tmp_path / "w_kinematic" / "metrics.json").read_text())
    assert m["reached"] and m["collisions"] == 0


@pytest.mark.parametrize(
    "argv_builder, needle",
    [
        (lambda t: ["simulate", str(t / "missing.yaml")], "missing.yaml: no such file"),
        (lambda t: ["simulate", "A", "--config", str(t / "bad_config.yaml"), "--no-plots", "--out", str(t)], "bad_config.yaml"),
        (lambda t: ["simulate", str(t / "bad_world.yaml"), "--start", "0", "0", "0", "--goal", "1", "0", "0"], "bad_world.yaml"),
        (lambda t: ["simulate", str(t / "w.yaml")], "give --start X Y Z and --goal X Y Z"),
        (lambda t: ["simulate", "A", "--duration", "-1"], "--duration must be > 0"),
        (lambda t: ["simulate", str(t / "w.yaml"), "--start", "2", "0", "0", "--goal", "4", "0", "0"], "contact with an obstacle"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(tmp_path, capsys, argv_builder, needle):
    (tmp_path / "bad_config.yaml").write_text("safety: {distance_m: -1}\n")
    (tmp_path / "bad_world.yaml").write_text("obstacles:\n  - {type: cylinder, center: [1, 1], radius: -2}\n")
    (tmp_path / "w.yaml").write_text("obstacles:\n  - {type: cylinder, center: [2.0, 0.0], radius: 0.3}\n")
    assert main(argv_builder(tmp_path)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pcmpc: error:") and needle in err[0], err


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        main(["--debug", "simulate", str(tmp_path / "missing.yaml")])


@pytest.mark.parametrize("cmd", [[], ["demo"], ["simulate"], ["scenarios"]])
def test_help_works(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main(cmd + ["--help"])
    assert e.value.code == 0
    assert "usage: pcmpc" in capsys.readouterr().out


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out
