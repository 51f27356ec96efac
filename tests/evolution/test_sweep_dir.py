"""A sweep's directory is named from its command's overrides, so that relaunching the same
command finds it again and resumes (conf/config.yaml, scripts/evolve.py sweep_name)."""

from tests.evolution.test_cli import TINY, evolve_module


def test_the_sweep_name_is_the_sorted_overrides_less_those_without_effect():
    name = evolve_module().sweep_name
    assert name(["seed=1,2", "+experiment=paper_low", "threads=2"]) == \
        "experiment=paper_low,seed=1,2"
    assert name(["threads=2", "seed=1,2", "experiment=paper_low", "generations=9"]) == \
        "experiment=paper_low,seed=1,2"
    assert name([]) == "defaults"
    assert name(["sim.x=a/b"]) == "sim.x=a-b"  # one directory, not two
    long = name([f"genome.k{i}={i}" for i in range(40)])
    assert len(long) == 111 and long != name([f"genome.k{i}={i}" for i in range(41)])


def test_the_same_command_relaunched_resumes_its_sweep_and_keeps_finished_points(tmp_path):
    from tests.evolution.test_cli import evolve

    args = ["-m", "seed=1,2", *TINY, "log.rerun=false"]
    first = evolve(*args, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    (sweep,) = (tmp_path / "multirun").iterdir()
    histories = sorted(sweep.glob("*/history.parquet"))
    assert len(histories) == 2
    stamps = [h.stat().st_mtime_ns for h in histories]
    again = evolve("-m", *reversed(args[1:]), "threads=1", cwd=tmp_path)  # order, threads: same
    assert again.returncode == 0, again.stderr
    assert list((tmp_path / "multirun").iterdir()) == [sweep]
    assert [h.stat().st_mtime_ns for h in histories] == stamps  # nothing recomputed
