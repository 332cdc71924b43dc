"""A study over fleet sizes gets the fleet-sizing figure; one fleet size does not."""

from __future__ import annotations

from pathlib import Path

from desmrta.report.build import FLEET, build_report
from desmrta.study.runner import run_study

TINY = Path(__file__).resolve().parent / "data" / "tiny"


def _study(tmp: Path, fleets: list[int]) -> Path:
    names = []
    for n in fleets:
        robots = "".join(
            f'[[robots]]\nid = "robot{i + 1}"\nstart = "{("dock_a", "dock_b")[i % 2]}"\n'
            for i in range(n)
        )
        text = (
            f'name = "tiny r{n}"\nworld = "{TINY}"\ntime_limit_s = 30.0\n{robots}'
            '[[tasks]]\nid = "task1"\nlocation = "task_a"\n'
            '[[humans]]\nid = "human1"\nroute = ["wp_a", "wp_b"]\n'
        )
        path = tmp / f"r{n}.toml"
        path.write_text(text, encoding="utf-8")
        names.append(f'"{path.name}"')
    study = tmp / "fleet.toml"
    study.write_text(
        f'name = "fleet"\nscenarios = [{", ".join(names)}]\nstrategies = ["non-adaptive"]\n'
        'perceptions = ["global"]\nruns = 2\nseed = 3\n',
        encoding="utf-8",
    )
    return study


def test_a_fleet_sizing_study_gets_the_fleet_figure(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_study(_study(tmp_path, [1, 2]), out, jobs=1, progress=False)
    summary = build_report(out)
    assert "img/fleet.png" in summary.files and "img/fleet.svg" in summary.files
    page = (out / "report" / "index.html").read_text(encoding="utf-8")
    assert FLEET in page
    svg = (out / "report" / "img" / "fleet.svg").read_text(encoding="utf-8")
    assert "1 people, N" in svg and "robots" in svg


def test_one_fleet_size_gets_no_fleet_figure(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_study(_study(tmp_path, [2]), out, jobs=1, progress=False)
    summary = build_report(out)
    assert not any("fleet" in f for f in summary.files)


def test_fleet_sizes_that_differ_in_their_tasks_too_get_no_fleet_figure(tmp_path: Path) -> None:
    """As the paper's study: 2 and 3 robots, but not at the same tasks and crowd."""
    study = _study(tmp_path, [1, 2])
    two = tmp_path / "r2.toml"
    two.write_text(
        two.read_text(encoding="utf-8") + '[[tasks]]\nid = "task2"\nlocation = "task_a"\n',
        encoding="utf-8",
    )
    out = tmp_path / "out"
    run_study(study, out, jobs=1, progress=False)
    summary = build_report(out)
    assert summary.ok == summary.runs == 4
    assert not any("fleet" in f for f in summary.files)


def test_the_fleet_figure_reads_mission_time_from_finished_runs_only() -> None:
    """A run stopped on a deadlock at 80 s did 1 task of 4: its mission time and its social
    cost, summed over a short run, are not a fast or gentle mission, so M2 and M3 read the
    finished run only; M5 (a smallest distance) and the share of tasks done read both."""
    from desmrta.report.figures import DONE, fleet_values

    tasks = [{"done": True}] * 4
    finished = {"finished": True, "metrics": {"M2": 500.0, "M3": 10.0, "M5": 0.7}, "tasks": tasks}
    stuck = {
        "finished": False,
        "metrics": {"M2": 80.0, "M3": 2.0, "M5": 0.4},
        "tasks": [{"done": True}] + [{"done": False}] * 3,
    }
    assert fleet_values("M2", [finished, stuck]) == [500.0]
    assert fleet_values("M3", [finished, stuck]) == [10.0]
    assert fleet_values("M5", [finished, stuck]) == [0.7, 0.4]
    assert fleet_values(DONE, [finished, stuck]) == [100.0, 25.0]
