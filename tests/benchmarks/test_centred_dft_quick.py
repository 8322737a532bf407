"""benchmarks/centred_dft on a small grid: its rows, and the centred DFT at the complex-GEMM path's error."""

from benchmarks import centred_dft


def test_rows_and_errors():
    rows = centred_dft.run(1e-3, 2, n=128, m=17)
    cases = {r["case"]: r for r in rows}
    assert set(cases) == {"complex GEMM", "centred", "fft2 N²"}
    assert cases["centred"]["error"] < 1e-5 and cases["complex GEMM"]["error"] < 1e-5
    assert abs(cases["fft2 N²"]["wall_x_fft2"] - 1.0) < 1e-12
