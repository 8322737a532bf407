"""What importing torchglare costs: no matplotlib (about 1 s on 2 cores) unless asked for, and nothing heavy
for ``import torchglare`` itself; colour-science's plotting still works for whoever uses it."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _run(code: str) -> str:
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_import_torchglare_loads_no_dependency():
    out = _run("import sys, torchglare, torchglare.cli, torchglare.commands\n"
               "print(sorted(m for m in ('torch', 'colour', 'kornia', 'matplotlib', 'scipy') if m in sys.modules))")
    assert out == "[]"


@pytest.mark.parametrize("use", [
    "torchglare.Glare; torchglare.spectral; torchglare.augment; torchglare.response; torchglare.io; torchglare.viewer",
    "import torchglare.spectral.spectrum",
    "from torchglare.scenes import SCENES; SCENES['night'](27, 48, seed=0)",
    "from torchglare.render import run_glare; import torchglare.pipeline.glare",
])
def test_using_torchglare_imports_no_matplotlib(use):
    code = f"import sys, torchglare\n{use}\nprint('colour' in sys.modules, 'matplotlib' in sys.modules)"
    assert _run(code).split()[1] == "False"


def test_colour_science_plotting_still_works_afterwards():
    code = ("import sys, torchglare.colorimetry, colour\n"
            "assert 'matplotlib' not in sys.modules\n"
            "import matplotlib; matplotlib.use('Agg')\n"
            "from unittest.mock import MagicMock\n"
            "fig, ax = colour.plotting.plot_single_sd(colour.SDS_ILLUMINANTS['D65'], show=False)\n"
            "print(type(fig).__name__, isinstance(sys.modules['matplotlib.pyplot'], MagicMock), "
            "isinstance(colour.plotting.plot_single_sd, MagicMock))")
    assert _run(code) == "Figure False False"


def test_matplotlib_loaded_first_is_left_alone():
    code = ("import matplotlib; matplotlib.use('Agg')\nimport sys, torchglare.colorimetry, colour\n"
            "print('colour.plotting' in sys.modules, type(colour.plotting.plot_single_sd).__name__)")
    assert _run(code) == "True function"


def test_help_imports_no_library():
    code = ("import sys\nfrom torchglare.cli import main\nrc = main(['--help'])\n"
            "print(rc, sorted(m for m in ('torch', 'colour', 'kornia', 'numpy') if m in sys.modules))")
    assert _run(code).splitlines()[-1] == "0 []"


def test_the_help_lines_of_unbuilt_subcommands_are_the_built_ones():
    """``torchglare --help`` (subcommands as help lines only) says what the full parser says."""
    from torchglare.cli import _COMMANDS, _parser

    assert _parser("").format_help() == _parser().format_help()
    for name in _COMMANDS:  # one built in full, the others as lines: the same listing
        assert _parser(name).format_help() == _parser().format_help()
