"""Catalog sweep: ranking, bad records, parallel = serial, outputs, CLI."""

import csv
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from tradespace import scenarios  # noqa: E402
from tradespace.cli import main  # noqa: E402
from tradespace.mission import pareto  # noqa: E402
from tradespace.mission.catalog import read_catalog  # noqa: E402
from tradespace.mission.sweep import SweepSpec, sweep, write_csv  # noqa: E402
from tradespace.model.checkpoint import shipped  # noqa: E402

CATALOG = Path(__file__).resolve().parents[2] / "shared" / "data" / "catalog" / "odap_3le_2022.txt"

# Four public element sets (Vanguard 1, 2 and two rocket bodies), a corrupt record between them.
THREE_LE = """0 VANGUARD 1
1 00005U 58002B   22022.55771106  .00000105  00000-0  15609-3 0  9990
2 00005  34.2401 228.9165 1843365 100.8944 280.3452 10.84849428268693
0 VANGUARD 2
1 00011U 59001A   22022.07744169  .00000743  00000-0  38448-3 0  9997
2 00011  32.8783  23.9148 1466442 306.6810  40.7578 11.85869111344275
0 BROKEN
1 00099U 59001A   22022.07744169  .00000743  00000-0  38448-3 0  9990
2 00099  32.8783  23.9148 1466442 306.6810  40.7578 11.85869111344271
0 VANGUARD R/B
1 00012U 59001B   22022.50382764  .00000760  00000-0  42726-3 0  9998
2 00012  32.9118 107.2978 1665924 266.9559  74.0006 11.44504080346892
0 VANGUARD R/B
1 00016U 58002A   22022.00558311  .00000114  00000-0  14678-3 0  9998
2 00016  34.2637 269.6746 2026603 178.2650 182.6409 10.48800609520106
"""


@pytest.fixture()
def small_catalog(tmp_path):
    path = tmp_path / "small.3le"
    path.write_text(THREE_LE.replace("\n", "\r\n"))
    return path


def _spec(refine=False):
    rep = pareto.representative()
    return SweepSpec(
        scenarios.REPRESENTATIVE.start(), rep.xf_rtn, 4.2 * 3600, 6.0 * 3600, 2, refine=refine
    )


def test_sweep_ranks_targets_and_parallel_equals_serial(small_catalog):
    entries = read_catalog(small_catalog).entries
    assert len(entries) == 4
    model = str(shipped("elliptic"))
    serial = sweep(entries, _spec(), model, workers=1, progress=False)
    parallel = sweep(entries, _spec(), model, workers=2, progress=False, chunk_targets=2)
    best = [t.best()[0] for t in serial.targets]
    assert best == sorted(best) and all(np.isfinite(best))
    assert [t.norad_id for t in serial.targets] == [t.norad_id for t in parallel.targets]
    np.testing.assert_allclose(
        [t.costs("art") for t in serial.targets],
        [t.costs("art") for t in parallel.targets],
        rtol=1e-4,
    )
    for t in serial.targets:
        assert len(t.tof_h) == 2 and t.status == "ok"
        assert np.all(t.costs("art") >= t.costs("cvx") * (1 - 1e-6))  # CVX is the lower bound
        assert all(
            p.art.c1 is not None and p.art.states is None for p in t.points
        )  # costs only, no trajectories
        assert t.best()[0] == min(t.costs("art"))


def test_sweep_on_a_dask_local_cluster_writes_the_local_csv(small_catalog, tmp_path):
    """The same sweep on a Dask LocalCluster and on local processes (same chunks): the same CSV,
    byte for byte (each chunk is one rollout batch, so the chunking, not the scheduler, sets it)."""
    distributed = pytest.importorskip("distributed")
    entries = read_catalog(small_catalog).entries
    model = str(shipped("elliptic"))
    local = sweep(entries, _spec(), model, workers=2, progress=False, chunk_targets=2)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cl:
        dask = sweep(
            entries, _spec(), model, scheduler=cl.scheduler_address, progress=False, chunk_targets=2
        )
    assert dask.workers.startswith("Dask tcp://")
    texts = [
        write_csv(r, tmp_path / f"{name}.csv").read_text()
        for name, r in (("local", local), ("dask", dask))
    ]
    assert texts[0] == texts[1] and len(texts[0].splitlines()) == 5


def test_refined_sweep_ranks_by_converged_scp(small_catalog):
    entries = [e for e in read_catalog(small_catalog).entries if e.norad_id == 12]
    res = sweep(entries, _spec(refine=True), str(shipped("elliptic")), workers=1, progress=False)
    (t,) = res.targets
    assert len(t.points) == 2 and any(t.converged())
    # the best is the lowest converged refinement; an unconverged one (here, with the least-dv
    # closing, the 6 h refinement stops "numerical" at 9.92 m/s) never ranks, whatever its cost
    assert t.best()[0] == min(d for d, c in zip(t.costs("scp"), t.converged()) if c)
    assert all(np.isfinite(t.costs("scp")))


def test_cli_sweep_writes_ranking_plot_and_skipped_records(small_catalog, tmp_path, capsys):
    out = tmp_path / "sw"
    assert (
        main(
            [
                "sweep",
                "--catalog",
                str(small_catalog),
                "--count",
                "2",
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert (
        "skipped" in captured.err and ":7:" in captured.err
    )  # the corrupt record's first line, reported
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [int(r["rank"]) for r in rows] == [1, 2, 3, 4]
    dv = [float(r["best_dv_mps"]) for r in rows]
    assert dv == sorted(dv)
    assert {r["best_dv_source"] for r in rows} == {
        "art"
    }  # not refined: the rollout's Δv, and it says so
    assert (out / "sweep.png").stat().st_size > 10_000
    assert "δM = -1.7156°" in (out / "sweep.html").read_text()  # the start every target got, stated
    assert ":7:" in (out / "skipped.txt").read_text()
    # a second sweep of a clean catalog into the same --out must not leave the first one's list behind
    clean = tmp_path / "clean.3le"
    clean.write_text("\n".join(THREE_LE.splitlines()[:6]) + "\n")
    assert (
        main(
            [
                "sweep",
                "--catalog",
                str(clean),
                "--count",
                "1",
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert not (out / "skipped.txt").exists()
    assert len(list(csv.DictReader((out / "sweep.csv").open()))) == 2


@pytest.mark.parametrize(
    "args, match",
    [
        (["--a-range", "5000", "9000"], "trained range"),
        (["--e-range", "0.2", "0.1"], "LOW < HIGH"),
        (["--name", "NOTHING*"], "no target"),
        (["--tof-min", "3"], "trained range 4.16 .. 6.00"),
        (["--tof-max", "9"], "context"),  # a hard limit: --force cannot lift it
        (["--tof-max", "9", "--force"], "context"),
        (["--initial-elements", "1,2,3"], "expected 6"),
        (["--initial-rtn", "0,0,0,0,0,0"], "--initial-elements or --initial-roe"),
    ],
)
def test_cli_sweep_refusals(small_catalog, tmp_path, capsys, args, match):
    assert (
        main(
            [
                "sweep",
                "--catalog",
                str(small_catalog),
                "--quiet",
                "--out",
                str(tmp_path / "r"),
                *args,
            ]
        )
        == 2
    )
    assert match in capsys.readouterr().err


def test_cli_sweep_missing_catalog(tmp_path, capsys):
    assert main(["sweep", "--catalog", str(tmp_path / "none.txt"), "--quiet"]) == 2
    assert "none.txt" in capsys.readouterr().err


def test_cli_sweep_flags_targets_the_start_state_does_not_fit(small_catalog, tmp_path, capsys):
    """A near-circular target among eccentric ones. Given as the paper's a·eROE numbers the start
    is a mean-anomaly offset of radians there: the sweep runs, warns with the count and the
    eccentricities, and sweep.csv carries every target's offset. The default start (the same
    scenario's element offsets) is the trained δM = −0.03 rad about every target: no warning."""
    near = THREE_LE.replace(
        "1843365", "0021070"
    )  # Vanguard 1 at e = 0.002107 (the same checksum digit)
    path = tmp_path / "near.3le"
    path.write_text(near)
    paper = ",".join(f"{v:.6g}" for v in scenarios.REPRESENTATIVE.x0)
    out = tmp_path / "nc"
    assert (
        main(
            [
                "sweep",
                "--catalog",
                str(path),
                "--count",
                "1",
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(out),
                f"--initial-roe={paper}",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "warning: 1 of 4 targets (e 0.00211 .. 0.00211)" in err and "start_dM_rad" in err
    rows = {int(r["norad_id"]): r for r in csv.DictReader((out / "sweep.csv").open())}
    assert abs(float(rows[5]["start_dM_rad"])) > 1.0
    assert all(abs(float(rows[k]["start_dM_rad"])) < 0.1 for k in (11, 12, 16))

    out = tmp_path / "default"
    assert (
        main(
            [
                "sweep",
                "--catalog",
                str(path),
                "--count",
                "1",
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "warning" not in capsys.readouterr().err
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert len(rows) == 4 and all(abs(float(r["start_dM_rad"]) + 0.0299) < 1e-3 for r in rows)


@pytest.mark.skipif(not CATALOG.exists(), reason="shared catalog not present")
def test_sweep_on_the_shared_catalog(tmp_path, capsys):
    out = tmp_path / "shared"
    assert (
        main(
            [
                "sweep",
                "--catalog",
                str(CATALOG),
                "--a-range",
                "6500",
                "10000",
                "--e-range",
                "0.1",
                "0.3",
                "--limit",
                "20",
                "--count",
                "2",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert len(rows) == 20
    assert all(6500 < float(r["a_km"]) < 10000 and 0.1 < float(r["e"]) < 0.3 for r in rows)
    assert (
        "JWST" in (out / "skipped.txt").read_text() or "0.98" in (out / "skipped.txt").read_text()
    )
