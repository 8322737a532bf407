"""Every public module of the propagation and response stages through the shared checks of
:class:`tests.module_tester.ModuleTester` (smoke, dtype, device, batch, gradcheck, functional
twin, pickling)."""

from __future__ import annotations

import pytest
import torch

from torchglare import optics, pipeline, response
from tests.module_tester import ModuleTester

GRID = optics.Grid(24, 1.2e-3)  # Δx = 50 µm; pupil 0.4 mm
OUT = optics.Grid(7, 14e-6)
LAM = torch.tensor([500e-9, 600e-9], dtype=torch.float64)


def _aperture(dtype, batch=None):
    """A complex pupil field that breaks every symmetry (a tilt, an off-centre bump)."""
    real = torch.float64 if dtype == torch.float64 else torch.float32
    x, y = GRID.meshgrid(torch.float64)
    disk = optics.circular_aperture(GRID, 0.4e-3, dtype=torch.float64)
    field = disk * (1 + 0.3 * torch.exp(-((x - 1e-4) ** 2 + y**2) / 1e-8)) * torch.exp(1j * x / 3e-4)
    if batch is not None:
        field = torch.stack([field * (1 + 0.2 * i) * torch.exp(1j * i * y / 4e-4) for i in range(batch)])
    return (field.to(torch.complex128 if real == torch.float64 else torch.complex64),)


class _OpticsTester(ModuleTester):
    rtol32 = 2e-4
    gradcheck_atol = 1e-6

    def inputs(self, dtype, batch=None):
        return _aperture(dtype, batch)

    def batch_axis(self):
        return 1  # wavelengths lead: (K, B, M, M)

    def _cdtype(self, dtype):
        return torch.complex128 if dtype == torch.float64 else torch.complex64


class TestPSFModule(_OpticsTester):
    settings = dict(wavelength=LAM, method="ochoa", supersample=2, check_sampling="ignore")

    def module(self, dtype):
        return optics.PSF(GRID, OUT, dtype=self._cdtype(dtype), **self.settings)

    def function(self, aperture):
        return optics.psf(aperture, GRID, OUT, **self.settings)


class TestPSFModuleFresnelFFT(TestPSFModule):
    settings = dict(wavelength=LAM, method="fresnel", transform="fft", check_sampling="ignore")


class TestPropagationModule(_OpticsTester):
    settings = dict(wavelength=LAM, distance=20e-3, focal_length=20e-3, method="ochoa", check_sampling="ignore")

    def module(self, dtype):
        return optics.Propagation(GRID, OUT, dtype=self._cdtype(dtype), **self.settings)

    def function(self, field):
        return optics.propagate(field, GRID, OUT, **self.settings)

    def output_dtype(self, dtype):
        return self._cdtype(dtype)


class TestPropagationModuleRS(TestPropagationModule):
    settings = dict(wavelength=LAM, distance=20e-3, focal_length=20e-3, method="rs", check_sampling="ignore")
    out = optics.Grid(7, 7 * GRID.spacing)  # on the pupil lattice: exact, no resampling

    def module(self, dtype):
        return optics.Propagation(GRID, self.out, dtype=self._cdtype(dtype), **self.settings)

    def function(self, field):
        return optics.propagate(field, GRID, self.out, **self.settings)


def _stimulus(dtype, batch=None):
    g = torch.Generator().manual_seed(7)
    lead = (batch,) if batch is not None else ()
    lms = 10 ** (torch.rand(*lead, 3, 3, 4, generator=g, dtype=torch.float64) * 4 - 1)  # 0.1 … 1000 cd/m²
    rod = 10 ** (torch.rand(*lead, 1, 3, 4, generator=g, dtype=torch.float64) * 1.5 - 1)  # below the rod clamp
    return lms.to(dtype), rod.to(dtype)


class TestGlareResponseModule(ModuleTester):
    settings = dict(ref_black=0.05, ref_white=120.0, k_cone=0.8, k_rod=1.3, encoding="srgb")
    gradcheck_atol = 1e-5

    def module(self, dtype):
        return response.GlareResponse(**self.settings)

    def function(self, lms, rod):
        return response.glare_response(lms, rod, **self.settings)

    def inputs(self, dtype, batch=None):
        return _stimulus(dtype, batch)


class TestGlareResponseModuleLinear(TestGlareResponseModule):
    settings = dict(ref_black=0.0, ref_white=50.0, rod_saturation=3.0, colourspace="Display P3")


class TestRgbToStimulusModule(ModuleTester):
    rtol32 = 1e-6

    def module(self, dtype):
        return response.RgbToStimulus("sRGB")

    def function(self, image):
        return response.rgb_to_stimulus(image, "sRGB")

    def inputs(self, dtype, batch=None):
        g = torch.Generator().manual_seed(3)
        lead = (batch,) if batch is not None else ()
        return ((torch.rand(*lead, 3, 4, 5, generator=g, dtype=torch.float64) * 100).to(dtype),)


class TestGlareStampModule(ModuleTester):
    """The image stage's stamping module (Sec. 7.3): sources pasted as kernels onto a background."""

    rtol32 = 1e-5

    def kernels(self):
        g = torch.Generator().manual_seed(5)
        k = torch.rand(4, 5, 5, generator=g, dtype=torch.float64) + 0.1
        return k / k.sum(dim=(-2, -1), keepdim=True)

    def module(self, dtype):
        return pipeline.GlareStamp(self.kernels(), ratio=torch.tensor([1.0, 0.9, 0.6, 2.4], dtype=torch.float64))

    def function(self, background, positions, luminance):
        return pipeline.stamp_glare(background, positions, luminance, self.kernels(),
                                    ratio=torch.tensor([1.0, 0.9, 0.6, 2.4], dtype=torch.float64))

    def inputs(self, dtype, batch=None):
        g = torch.Generator().manual_seed(9)
        b = batch or 1
        background = torch.rand(b, 3, 8, 9, generator=g, dtype=torch.float64) * 10
        positions = torch.tensor([[2.3, 3.6], [6.7, 1.2]], dtype=torch.float64) + 0.4 * torch.rand(b, 2, 2, generator=g,
                                                                                                       dtype=torch.float64)
        luminance = torch.rand(b, 2, generator=g, dtype=torch.float64) * 1e3 + 10
        return background.to(dtype), positions, luminance.to(dtype)

    def sample(self, inputs, i):
        return tuple(t[i : i + 1] for t in inputs)

    def sample_output(self, output, i):
        return output[i : i + 1]


@pytest.fixture(scope="module")
def glare_psf_cache(tmp_path_factory):
    """One PSF computation per precision for all of TestGlareModule (each test builds a new module)."""
    return tmp_path_factory.mktemp("glare-psf-cache")


class TestGlareModule(ModuleTester):
    """The whole framework on an image (``torchglare.Glare``), with the eye and the reference white
    fixed so that a call is one differentiable function of the image (the source mask and plan are
    held fixed for a call, as documented)."""

    rtol32 = 2e-4
    gradcheck_atol = 1e-6
    cache_dir = None

    @pytest.fixture(autouse=True)
    def _psf_cache(self, glare_psf_cache):
        self.cache_dir = glare_psf_cache

    def settings(self):
        import math

        from torchglare.eye import Eye

        return dict(field_of_view=math.radians(20), eye=Eye(1.5e-3, particles=None), ref_white=80.0,
                    clamp=False, max_wavelengths=3, max_window=9, max_pupil_size=576, cache=self.cache_dir, progress=False)

    def module(self, dtype):
        return pipeline.Glare(**self.settings())

    def function(self, image):
        return pipeline.glare(image, **self.settings())

    def inputs(self, dtype, batch=None):
        image = torch.full((1, 3, 12, 16), 2.0, dtype=torch.float64)
        image[0, :, 6, 8] = torch.tensor([4e4, 3e4, 2e4], dtype=torch.float64)  # one source far above threshold
        image = image + 0.5 * torch.rand(image.shape, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
        if batch is not None:
            image = image.expand(batch, -1, -1, -1).clone()
        return (image.to(dtype),)

    def sample(self, inputs, i):
        return tuple(t[i : i + 1] for t in inputs)

    def sample_output(self, output, i):
        return output[i : i + 1]
