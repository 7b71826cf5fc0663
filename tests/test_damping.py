"""The causal constant-loss damping law (poro_model.ground.damping), analytic checks.

* its loss factor over the band, its symmetry and normalisation, and the wiring into the
  track's springs and the media's moduli;
* causality: impulse responses by FFT (track on rigid ground, closed form; a soil layer on a
  rigid base through the stiffness code) have no response before t = 0, where the seed's
  hysteretic law puts a large share of the static deflection;
* the FMU (constant-loss track on rigid ground) reproduces the frequency-domain moving
  receptance of a harmonic force.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.ground.damping import ConstantLoss, ParameterError, modulus_factor
from poro_model.ground.layers import Ground, Layer, Rigid
from poro_model.ground.materials import BiotMedium, ElasticMedium
from poro_model.ground.stiffness import surface_flexibility
from poro_model.track import Track, track_response, track_springs

SEED_TRACK = load_case(DEFAULT_CASE).track          # seed 4.2 track: pad loss 0.2, ballast 1.0


def _log_grid(f_min, f_max, n=4001):
    return np.logspace(math.log10(f_min), math.log10(f_max), n)


# ---------------------------------------------------------------------------------------
# the law
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("eta", [0.03, 0.2, 1.0])
@pytest.mark.parametrize("band, f_ref", [((1.0, 100.0), 64.0), ((0.5, 1000.0), 10.0), ((10.0, 20.0), 15.0)])
def test_loss_factor_stays_within_5_percent_over_the_band(eta, band, f_ref):
    # +-5 % is the requirement; measured max |eta_fit/eta - 1| on this 4001-point grid
    # (edges included, denser than the fit's own check grid): 0.01-0.24 % for these cases.
    law = ConstantLoss(eta, *band, f_ref)
    w = 2 * math.pi * _log_grid(*band)
    err = np.abs(law.loss_factor(w) / eta - 1)
    assert err.max() < 0.05
    assert abs(err.max() - law.band_error) < 0.01          # the reported fit error is the real one
    # real signals: s(-Omega) = conj s(Omega); normalised at f_ref: Re s = 1 there
    assert np.allclose(law.factor(-w), np.conj(law.factor(w)), rtol=1e-14, atol=0)
    assert law.factor(2 * math.pi * f_ref).real == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("eta", [0.03, 0.2, 1.0])
def test_relaxation_limits_outside_the_band(eta):
    # A Maxwell body: Re s rises monotonically from the static (relaxed) ratio m0 to the
    # unrelaxed m0 + sum m_l, and the loss vanishes far outside the band (here 2 decades
    # beyond the mechanisms: < 5 % of eta) and at Omega = 0 (no loss on a static load).
    law = ConstantLoss(eta, 1.0, 100.0, 64.0)
    w = 2 * math.pi * np.logspace(-4, 6, 3001)
    s = law.factor(w)
    assert np.all(np.diff(s.real) >= 0)
    assert law.factor(0.0).imag == 0 and law.factor(0.0).real == pytest.approx(law.relaxed_ratio, rel=1e-12)
    assert 0 < law.relaxed_ratio < 1 < law.unrelaxed_ratio
    assert s[-1].real == pytest.approx(law.unrelaxed_ratio, rel=1e-6)
    far = np.abs(law.loss_factor(2 * math.pi * np.array([1e-3, 1e5])))
    assert np.all(far < 0.05 * eta)
    # Kramers-Kronig on the real part: the stiffness rise across the band is the causal
    # constant-Q law's, Kjartansson's (f_max/f_min)^(2/pi atan eta); measured <= 0.15 % -> 1 %
    ratio = (law.factor(2 * math.pi * 100.0) / law.factor(2 * math.pi * 1.0)).real
    kjartansson = 100.0 ** (2 / math.pi * math.atan(eta))
    assert ratio == pytest.approx(kjartansson, rel=0.01)


def test_zero_loss_is_elastic_and_bad_parameters_are_refused():
    assert np.all(ConstantLoss(0.0, 1.0, 100.0, 10.0).factor(np.array([-5.0, 0.0, 7.0])) == 1.0)
    for args, text in [((0.2, 100.0, 1.0, 10.0), "0 < f_min < f_max"),
                       ((0.2, 1.0, 100.0, 500.0), "f_ref = 500.0 is outside"),
                       ((3.0, 1.0, 100.0, 10.0), "eta = 3.0 is outside"),
                       ((2.0, 0.001, 1e3, 10.0), "static stiffness"),
                       ((0.2, 1.0, 1e7, 10.0), "spans more than")]:
        with pytest.raises(ParameterError, match=text):
            ConstantLoss(*args)
    with pytest.raises(ParameterError, match="damping = 'coulomb'"):
        modulus_factor("coulomb", 0.1, 1.0)


def test_track_springs_and_media_moduli_follow_the_law():
    w = 2 * math.pi * _log_grid(2.0, 200.0, 301)
    track = replace(SEED_TRACK, damping="constant-loss", damping_band=[2.0, 200.0], damping_frequency=30.0)
    assert track.damping_band == (2.0, 200.0)                  # a list (TOML, JSON) becomes a tuple
    assert Track(**track.as_dict()) == track                    # the table's round trip
    kp, kb = track_springs(track, w)
    for k, k0, eta in ((kp, track.pad_stiffness, track.pad_loss), (kb, track.ballast_stiffness, track.ballast_loss)):
        assert np.max(np.abs(k.imag / k.real / eta - 1)) < 0.05
        assert k0 * ConstantLoss(eta, 2.0, 200.0, 30.0).factor(w) == pytest.approx(k, rel=1e-14)
    med = ElasticMedium(1e8, 1e8, 2000.0, 0.03, damping="constant-loss", damping_band=(2.0, 200.0),
                        damping_frequency=30.0)
    lam, mu = med.moduli(w)
    assert np.max(np.abs(mu.imag / mu.real / 0.03 - 1)) < 0.05 and np.allclose(lam, mu * 1.0)
    biot = BiotMedium(2.33e8, 1e8, 1816.0, 1000.0, 0.4, 1.0, 5.56e9, 1.0, 1e-9, 0.03,
                      damping="constant-loss", damping_band=(2.0, 200.0), damping_frequency=30.0)
    lam0, mu = biot.moduli(-w)
    assert np.max(np.abs(mu.imag / mu.real / -0.03 - 1)) < 0.05
    assert biot.drained().damping == "constant-loss" and biot.undrained().damping_band == (2.0, 200.0)
    # the default stays the seed's hysteretic law
    assert ElasticMedium(1e8, 1e8, 2000.0, 0.03).moduli(w)[1] == pytest.approx(1e8 * (1 + 0.03j), rel=1e-15)


# ---------------------------------------------------------------------------------------
# causality: impulse responses by FFT
# ---------------------------------------------------------------------------------------
def _impulse(transfer, T, fs, f_c):
    """h(t) = (1/2 pi) int H(W) L(W) e^{i W t} dW by FFT on a period T, rate fs; L is the
    causal low-pass 1/(1 + i W/W_c)^2 (poles at W = i W_c), which keeps a causal h causal
    and makes the sampled spectrum decay. Returns (energy share before t = 0, integral
    before t = 0 over H(0), integral of h over H(0))."""
    n = int(round(T * fs))
    dw = 2 * math.pi / T
    W = np.fft.fftfreq(n, d=1.0 / n) * dw
    H = transfer(W)
    h = np.fft.ifft(H / (1 + 1j * W / (2 * math.pi * f_c)) ** 2).real * n * dw / (2 * math.pi)
    t = np.fft.fftfreq(n, d=fs / n)
    pre = h[t < 0]
    H0 = H[0].real
    return np.sum(pre ** 2) / np.sum(h ** 2), pre.sum() / fs / H0, h.sum() / fs / H0


@pytest.mark.parametrize("kx", [0.0, 1.0])
def test_track_impulse_response_vanishes_before_t0(kx):
    # Seed track (pad loss 0.2, ballast loss 1.0) on rigid ground, rail response to an impulse
    # of rail load at wavenumber kx (closed form, A6 = 0), period 64 s, 8192 Hz, f_c = 400 Hz.
    # Constant-loss (band 1-100 Hz, f_ref 30 Hz): measured energy share before t = 0 5e-11
    # (kx = 0) and 6e-11 (kx = 1), integral 3e-7 and 4e-7 of the static deflection (the FFT's
    # truncation at Nyquist) -> bounds 1e-8 and 1e-5. The hysteretic law: 3.6e-3 and -0.67
    # (kx = 0), 2.6e-3 and -0.61 (kx = 1) -> it fails them by far.
    def run(track):
        return _impulse(lambda W: track_response(track, kx, W, 0.0)["rail"], 64.0, 8192.0, 400.0)

    e_c, pre_c, total_c = run(replace(SEED_TRACK, damping="constant-loss", damping_frequency=30.0))
    e_h, pre_h, total_h = run(replace(SEED_TRACK, damping="hysteretic"))
    assert total_c == pytest.approx(1.0, abs=1e-4) and total_h == pytest.approx(1.0, abs=1e-4)
    assert e_c < 1e-8 and abs(pre_c) < 1e-5
    assert e_h > 1e-3 and abs(pre_h) > 0.3


@pytest.mark.parametrize("medium", ["elastic", "biot"])
def test_soil_impulse_response_vanishes_before_t0(medium):
    # A 2 m soil layer on a rigid base, loss factor 0.2, surface flexibility G(kr, W) from the
    # stiffness code (kr = 0 elastic, kr = 0.5 rad/m Biot, K = 1e-7), period 16 s, 8192 Hz,
    # f_c = 300 Hz. Constant-loss (band 1-200 Hz): measured energy share before t = 0 1.0e-9
    # (elastic) and 4.7e-9 (Biot), integral 2.2e-6 and 2.7e-6 of the static flexibility (the
    # FFT's truncation at Nyquist: twice the rate gives ~30x less energy) -> bounds 1e-7 and
    # 5e-5. Hysteretic: 2.1e-3 and -0.43 (elastic), 3.3e-3 and -0.36 (Biot) -> fails them.
    def make(law):
        if medium == "elastic":
            return ElasticMedium(1e8, 1e8, 2000.0, 0.2, damping=law, damping_band=(1.0, 200.0)), 0.0
        return BiotMedium(2.33e8, 1e8, 1816.0, 1000.0, 0.4, 1.0, 5.56e9, 1.0, 1e-7, 0.2, damping=law,
                          damping_band=(1.0, 200.0)), 0.5

    def run(law):
        med, kr = make(law)
        ground = Ground((Layer(med, 2.0),), Rigid())
        return _impulse(lambda W: surface_flexibility(ground, kr, W), 16.0, 8192.0, 300.0)

    e_c, pre_c, total_c = run("constant-loss")
    e_h, pre_h, _ = run("hysteretic")
    assert total_c == pytest.approx(1.0, abs=1e-3)
    assert e_c < 1e-7 and abs(pre_c) < 5e-5
    assert e_h > 1e-3 and abs(pre_h) > 0.2


# ---------------------------------------------------------------------------------------
# the FMU's harmonic amplitude
# ---------------------------------------------------------------------------------------
SPEED, DT, MEMORY = 20.0, 1e-3, 0.5


def _rigid_table(track):
    from poro_model.receptance import Envelope, ReceptanceTable

    return ReceptanceTable.compute(Ground((), Rigid()), track, Envelope(60.0, SPEED, 1.0, ()), workers=1)


def _direct_moving_receptance(track, w):
    """H(0, w) = (1/2 pi) int T_rigid(kx, w - kx c) dkx by a fine trapezoid on |kx| < 80 rad/m
    (independent of the table and kernel code; the tail beyond is ~1/(EI kx^4))."""
    k = np.arange(-80.0, 80.0, 5e-4)
    return np.trapezoid(track_response(track, k, w - k * SPEED, 0.0)["rail"], k) / (2 * math.pi)


def test_fmu_harmonic_amplitude_matches_frequency_domain(tmp_path):
    # The seed track with the constant-loss law (band 1-100 Hz, f_ref 30 Hz) on rigid ground,
    # one wheel at 20 m/s, step 1 ms, 0.5 s memory. F = cos(w t) held over each step: the
    # steady rail response has the complex amplitude H(w) Z(w)/dt (ZOH, see test_fmu_physics)
    # with H the frequency-domain moving receptance. Required within 1 %; measured 0.11 % at
    # 10 Hz and 0.28 % at 25 Hz (the same with 1 s and 2 s of memory). The hysteretic law's
    # kernels (its precursor folded into the first tap) miss the same identity by 14 % at
    # 10 Hz (amplitude 0.88), 18 % at 25 Hz.
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from poro_model.fmu.build import build_fmu
    from poro_model.fmu.kernel_file import make_kernels, write_kernel_file
    from poro_model.receptance import zoh_kernels
    from poro_model.receptance.kernels import _Z

    track = replace(SEED_TRACK, damping="constant-loss", damping_band=(1.0, 100.0), damping_frequency=30.0)
    arrays, _ = make_kernels(_rigid_table(track), SPEED, DT, (0.0,), (), memory=MEMORY)
    path = build_fmu(write_kernel_file(tmp_path / "kernels.npz", arrays), tmp_path / "cl.fmu",
                     model_name="ConstantLoss")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(path))
    n = int(MEMORY / DT) + 600
    for f in (10.0, 25.0):
        w = 2 * math.pi * f
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"f{f:g}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        out = np.empty(n)
        for k in range(n):
            fmu.setReal([vr["wheel_force_1"]], [math.cos(w * k * DT)])
            fmu.doStep(k * DT, DT)
            out[k] = fmu.getReal([vr["rail_displacement_1"]])[0]
        fmu.terminate()
        fmu.freeInstance()
        tail = np.arange(n - 400, n)
        A = np.stack([np.cos(w * (tail + 1) * DT), np.sin(w * (tail + 1) * DT)], axis=1)
        (a, b), *_ = np.linalg.lstsq(A, out[tail], rcond=None)
        expect = _direct_moving_receptance(track, w) * _Z(w, DT) / DT
        assert abs((a - 1j * b) - expect) < 1e-2 * abs(expect), f
    # the same identity on the hysteretic law's kernels fails (non-causal law)
    hyst = replace(SEED_TRACK, damping="hysteretic")
    w = 2 * math.pi * 10.0
    r, _ = zoh_kernels(_rigid_table(hyst), SPEED, DT, [0.0], int(MEMORY / DT), "rail")
    R = np.sum(r[:, 0] * np.exp(-1j * w * DT * np.arange(r.shape[0]))) * np.exp(-1j * w * DT)
    expect = _direct_moving_receptance(hyst, w) * _Z(w, DT) / DT
    assert abs(R - expect) > 0.05 * abs(expect)
