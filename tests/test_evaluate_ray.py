"""`repeat-feeding evaluate --executor ray` on a local Ray (2 CPUs, no dashboard): the same
per-item rows as the local executor, a plate whose worker dies is retried, a rerun resumes.
Ray is the optional extra '.[ray]': without it these tests skip."""
import csv
import os

import pytest

ray = pytest.importorskip("ray")

from repeat_feeding.cli import main  # noqa: E402
from repeat_feeding.evaluate import parse_plates  # noqa: E402
from repeat_feeding.executors import run_local, run_plate_task, run_ray  # noqa: E402
from repeat_feeding.pipeline import LoopConfig  # noqa: E402

# no candidates: nothing simulated, each plate is perception and prediction only (a few seconds)
CFG = LoopConfig(arch="cpu", candidates=())


def _key(rows):
    return sorted(tuple(sorted(r.items())) for r in rows)


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def test_ray_gives_the_same_rows_as_the_local_executor(local_ray):
    specs = parse_plates("generated:3", seed=3000)
    local = {o.name: o for o in run_local(specs, CFG)}
    remote = {o.name: o for o in run_ray(specs, CFG, threads=1)}
    assert set(remote) == {s.name for s in specs} and all(o.error is None for o in remote.values())
    for name, o in local.items():
        assert _key(remote[name].rows) == _key(o.rows), name


def test_a_plate_whose_worker_dies_is_retried_and_not_lost(local_ray, tmp_path):
    marker = tmp_path / "died"

    def die_once(spec, config, threads):
        if spec.name.endswith("_3001") and not marker.exists():
            marker.write_text("x")
            os._exit(1)  # the worker process dies mid-task, as a killed or crashed worker does
        return run_plate_task(spec, config, threads)

    specs = parse_plates("generated:2", seed=3000)
    out = {o.name: o for o in run_ray(specs, CFG, threads=1, task=die_once)}
    assert marker.exists()  # the first try did die
    assert all(o.error is None and o.rows for o in out.values()), {n: o.error for n, o in out.items()}


def test_the_cli_on_ray_writes_the_tables_and_a_rerun_resumes(local_ray, tmp_path, capsys):
    args = ["evaluate", "--plates", "generated:2", "--seed", "3000", "--executor", "ray", "--candidates", "",
            "--arch", "cpu", "--out", str(tmp_path)]
    assert main(args) == 0
    plates = list(csv.DictReader(open(tmp_path / "evaluation_plates.csv")))
    assert sorted(r["plate"] for r in plates) == ["gen_medium_3001", "gen_simple_3000"]
    items = list(csv.DictReader(open(tmp_path / "evaluation_items.csv")))
    assert {r["level"] for r in items} == {"simple", "medium"}
    capsys.readouterr()
    assert main(args) == 0
    assert "2 plate(s) already done" in capsys.readouterr().err
    assert len(list(csv.DictReader(open(tmp_path / "evaluation_items.csv")))) == len(items)
