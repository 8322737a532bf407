"""benchmarks/psf_vs_peers: the ratio table (fastest prysm row, faster and slower torchglare pass) and the
CSV round trip of --render, on fake rows (no timing)."""

import pytest

from benchmarks import psf_vs_peers as b


def _rows():
    base = dict(a_mm=1.0, N=2048, W_mm=2.2, M=129, ref_convergence=1e-15, load=1.0)
    rows = []
    for pass_, t in (("before", 0.05), ("after", 0.08)):
        for case in ("psf cold (factor_cache=False)", "psf warm (factor cache filled)", "PSF module"):
            rows.append(base | dict(library="torchglare", case=case, dtype="complex64", threads=2, pass_=pass_,
                                    median_s=t * (4 if "cold" in case else 1), min_s=t, err_ref=6e-4, err_c128=6e-7))
        rows.append(base | dict(library="torchglare", case="fft2 N² (unit)", dtype="complex64", threads=2,
                                pass_=pass_, median_s=0.02, min_s=0.02))
    rows.append(base | dict(library="diffractio 1.0.0", case="czt (grid fix)", dtype="complex128", threads=1,
                            pass_="peer", status="ok", median_s=2.0, min_s=1.5, err_ref=6.1e-4))
    for threads, t in ((1, 0.15), (2, 0.40)):
        rows.append(base | dict(library="prysm 0.21.1", case="mdft", dtype="complex64", threads=threads,
                                pass_="peer", status="ok", median_s=t, min_s=t, err_ref=1.6e-2))
    rows.append(base | dict(library="prysm 0.21.1", case="mdft", dtype="complex128", threads=1, pass_="peer",
                            status="error", note="boom"))
    return rows


def test_ratios_use_the_fastest_peer_and_both_passes():
    warm = next(r for r in b.ratios(_rows()) if r["case"].startswith("psf warm"))
    assert warm["median_s"] == 0.05 and warm["slow_s"] == 0.08
    assert warm["x_diffractio"] == pytest.approx(40.0) and warm["x_diffractio_slow"] == pytest.approx(25.0)
    assert warm["x_prysm"] == pytest.approx(3.0) and warm["prysm_row"] == "complex64 t1"
    assert warm["diffractio_err"] == 6.1e-4 and warm["err_ref"] == 6e-4


def test_render_round_trip(tmp_path):
    text = b.write(_rows(), tmp_path, 2)
    again = b.write(b.read_csv(tmp_path / "psf_vs_peers.csv"), tmp_path, 2)
    assert text == again
    assert "| 1 | prysm 0.21.1 | mdft | complex128 | 1 | error |" in text
    assert (tmp_path / "psf_vs_peers.png").stat().st_size > 0
