"""Two-rail FMU layout: the variable table, the kernel file's two-rail keys, and the runtime's
routing of each contact to its side's soil kernels (synthetic kernels against a direct
convolution; the physics of real two-rail kernels is in test_two_rail_fmu.py, slow)."""

import shutil
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from poro_model.fmu.build import build_fmu
from poro_model.fmu.kernel_file import KernelFileError, write_kernel_file
from poro_model.fmu.runtime.kernels import decode_kernels
from poro_model.fmu.variables import fmu_variables

N, NO, N_MEM, DT, SPEED = 2, 2, 40, 1e-3, 25.0


def test_variable_table_two_rail_layout():
    names = [v.name for v in fmu_variables(N, 1, rails=2)]
    assert names[:5] == ["speed", "wheel_position_left_1", "wheel_position_left_2",
                         "wheel_position_right_1", "wheel_position_right_2"]
    assert names[7:11] == ["wheel_force_left_1", "wheel_force_left_2", "wheel_force_right_1",
                           "wheel_force_right_2"]
    comp = [n for n in names if n.startswith("rail_compliance")]
    assert comp[:4] == ["rail_compliance_left1_left1", "rail_compliance_left1_left2",
                        "rail_compliance_left1_right1", "rail_compliance_left1_right2"]
    assert len(comp) == (2 * N) ** 2 and comp[-1] == "rail_compliance_right2_right2"
    # the single-rail table keeps its names
    one = [v.name for v in fmu_variables(2, 0)]
    # speed, 5 per-wheel groups of 2, 4 compliances, train_position, 2 preloads
    assert "wheel_force_2" in one and "rail_compliance_1_2" in one and len(one) == 1 + 2 * 5 + 4 + 1 + 2
    assert one[-3:] == ["train_position", "wheel_preload_1", "wheel_preload_2"]
    assert names[-4:] == ["wheel_preload_left_1", "wheel_preload_left_2", "wheel_preload_right_1",
                          "wheel_preload_right_2"]


def _arrays(**override):
    rng = np.random.default_rng(0)
    nw = 2 * N
    lag = np.arange(N_MEM)
    A = rng.normal(size=(nw, nw))
    C = (A @ A.T + nw * np.eye(nw)) * 1e-9
    xi = np.linspace(-2.0, 2.0, 41)
    shape = np.exp(-(xi[:, None] / 0.8) ** 2) * np.exp(-lag / 10.0)[None, :]
    data = dict(dt=DT, speed=SPEED, n_mem=N_MEM,
                wheel_position=np.array([-0.5, 0.3, -0.5, 0.3]), observer_x=np.array([0.0, 0.4]),
                observer_y=np.array([3.0, -3.0]), rail=C[None] * np.exp(-lag / 8.0)[:, None, None],
                ballast=0.4 * C[None] * np.exp(-lag / 9.0)[:, None, None], soil_xi=xi,
                soil=np.stack([1e-10 * shape, 2e-10 * shape]), rails=2,
                contact_side=np.array([0, 0, 1, 1]),
                soil_right=np.stack([-3e-10 * shape, 0.5e-10 * shape]))
    data.update(override)
    return data


@pytest.mark.parametrize("change, msg", [
    ({"soil_right": None}, "needs 'soil_right'"),
    ({"contact_side": np.array([0, 2, 1, 1])}, "contact_side must hold"),
    ({"rails": 3}, "rails must be 2"),
])
def test_kernel_file_two_rail_keys_are_checked(tmp_path, change, msg):
    data = {k: v for k, v in _arrays(**change).items() if v is not None}
    with pytest.raises(KernelFileError, match=msg):
        write_kernel_file(tmp_path / "k.bin", data)
    one = {k: v for k, v in _arrays().items() if k not in ("rails", "soil_right")}
    with pytest.raises(KernelFileError, match="needs 'rails' = 2"):
        write_kernel_file(tmp_path / "k.bin", one)


def _reference(k, forces):
    """Direct convolution with the soil kernel set of each contact's side."""
    n_steps, nw = forces.shape
    rail, soil = np.zeros((n_steps, nw)), np.zeros((n_steps, NO))
    sets = (k["soil"], k["soil_right"])
    for n in range(n_steps):
        m = np.arange(max(0, n - N_MEM + 1), n + 1)
        lag = n - m
        rail[n] = np.einsum("lji,li->j", k["rail"][lag], forces[m])
        xw = k["wheel_position"][None, :] + SPEED * (m[:, None] + 0.5) * DT
        for j in range(NO):
            for i in range(nw):
                S = sets[k["contact_side"][i]][j]
                xi = k["observer_x"][j] - xw[:, i]
                g = [np.interp(x, k["soil_xi"], S[:, L], left=0.0, right=0.0) for x, L in zip(xi, lag)]
                soil[n, j] += np.sum(np.array(g) * forces[m, i])
    return rail, soil


def _run(path, forces):
    """rail (4) and soil (2) outputs of an FMU over ``forces`` (n_steps, 4 contacts)."""
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="t")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    names_in = [f"wheel_force_{s}_{i}" for s in ("left", "right") for i in (1, 2)]
    names_out = [f"rail_displacement_{s}_{i}" for s in ("left", "right") for i in (1, 2)] + \
        ["soil_displacement_1", "soil_displacement_2"]
    out, t = [], 0.0
    try:
        for f in forces:
            fmu.setReal([vr[n] for n in names_in], list(f))
            fmu.doStep(t, DT)
            t += DT
            out.append(fmu.getReal([vr[n] for n in names_out]))
    finally:
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
    return np.array(out)


@pytest.fixture(scope="module")
def two_rail_fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("two_rail")
    kpath = write_kernel_file(d / "kernels.bin", _arrays())
    return kpath, {rt: build_fmu(kpath, d / f"two_{rt}.fmu", model_name="TwoRailLayout", runtime=rt,
                                 platforms=["x86_64-linux"]) for rt in ("python", "native")}


def test_two_rail_kernel_file_layout(two_rail_fmus, tmp_path):
    # the two-rail extension: header size 72 with rails = 2, both soil sets read back (float32);
    # a one-rail file keeps the 64-byte header
    kpath, _ = two_rail_fmus
    buf = Path(kpath).read_bytes()
    assert np.frombuffer(buf, "<u4", count=4, offset=8).tolist()[:2] == [2, 72]
    assert np.frombuffer(buf, "<u4", count=2, offset=64).tolist() == [2, 0]
    back, ref = decode_kernels(buf), _arrays()
    assert back["rails"] == 2 and back["contact_side"].tolist() == [0, 0, 1, 1]
    for key in ("rail", "soil", "soil_right"):
        np.testing.assert_allclose(back[key], ref[key], rtol=1e-6, atol=1e-5 * np.abs(ref[key]).max())
    one = {k: v for k, v in ref.items() if k not in ("rails", "contact_side", "soil_right")}
    one_buf = Path(write_kernel_file(tmp_path / "one.bin", one)).read_bytes()
    assert np.frombuffer(one_buf, "<u4", count=2, offset=8).tolist() == [2, 64]
    assert "rails" not in decode_kernels(one_buf)


@pytest.mark.parametrize("runtime", ["python", "native"])
def test_runtime_routes_each_contact_to_its_side(two_rail_fmus, runtime):
    kpath, fmus = two_rail_fmus
    k = decode_kernels(Path(kpath).read_bytes())   # the stored (float32, trimmed) kernels
    forces = np.random.default_rng(2).normal(size=(120, 4)) * 1e3
    out = _run(fmus[runtime], forces)
    rail, soil = _reference(k, forces)
    np.testing.assert_allclose(out[:, :4], rail, rtol=1e-9, atol=1e-9 * np.abs(rail).max())
    np.testing.assert_allclose(out[:, 4:], soil, rtol=1e-9, atol=1e-9 * np.abs(soil).max())
    assert np.abs(soil).max() > 0


def test_two_rail_native_equals_python(two_rail_fmus):
    # both runtimes over the same forces, each output to 1e-12 of its maximum (summation order)
    _, fmus = two_rail_fmus
    forces = 1e4 + np.random.default_rng(3).normal(size=(150, 4)) * 1e3
    a, b = _run(fmus["native"], forces), _run(fmus["python"], forces)
    for col in range(a.shape[1]):
        scale = np.abs(b[:, col]).max()
        assert scale > 0
        assert np.abs(a[:, col] - b[:, col]).max() <= 1e-12 * scale, col


def test_two_rail_model_description_names(two_rail_fmus):
    _, fmus = two_rail_fmus
    md = read_model_description(str(fmus["native"]))
    names = [v.name for v in md.modelVariables]
    assert names == [v.name for v in fmu_variables(2, NO, rails=2)]
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    k = _arrays()
    assert start["wheel_position_right_2"] == k["wheel_position"][3]


def test_two_rail_table_file_round_trip(tmp_path):
    # on rigid ground the table needs no ky quadrature (fast): the stored roll quantities and
    # soil rows survive save/load, and T_rigid of the roll is the closed form's
    from poro_model.ground.layers import Ground, Rigid
    from poro_model.receptance import Envelope, ReceptanceTable
    from poro_model.track import Track, two_rail_modes

    track = Track(E=2.11e11, I=3.055e-5, rail_mass=60.34, pad_stiffness=6e7, pad_loss=0.2,
                  sleeper_mass=382.0, ballast_mass=2400.0, ballast_stiffness=6.3e8, ballast_loss=1.0,
                  ballast_half_width=1.5, rails=2, rail_spacing=1.5)
    tab = ReceptanceTable.compute(Ground((), Rigid()), track, Envelope(30.0, 10.0, 5.0, (5.0,)), workers=1)
    assert tab.quantities[3:] == ("rail_roll", "sleeper_roll", "ballast_roll")
    assert tab.soil.shape[0] == 2
    path = tab.save(tmp_path / "two.npz")
    back = ReceptanceTable.load(path)
    assert back.track == track and back.quantities == tab.quantities
    for q in tab.quantities:
        np.testing.assert_array_equal(back.delta[q], tab.delta[q])
    m = two_rail_modes(track, 0.7, 40.0, 0.0, 0.0)
    assert back.rigid("rail_roll", 0.7, 40.0) == m["rail_roll"]
    assert back.rigid("sleeper_roll", 0.7, 40.0) == m["sleeper_roll"] * 0.75
    assert back.soil_row(0, roll=True) == 1


def test_contacts_must_be_left_then_right(two_rail_fmus, tmp_path, capsys):
    # the variable layout needs the left wheels then the right wheels: the builder refuses other
    # orders, and so does the C runtime on a kernel file changed inside a built FMU
    kpath, fmus = two_rail_fmus
    mixed = write_kernel_file(tmp_path / "mixed.bin", _arrays(contact_side=np.array([0, 1, 0, 1])))
    with pytest.raises(ValueError, match="left wheels' contacts then the right wheels'"):
        build_fmu(mixed, tmp_path / "mixed.fmu", runtime="python")
    md = read_model_description(str(fmus["native"]))
    unzip = extract(str(fmus["native"]))
    try:
        (Path(unzip) / "resources" / "kernels.bin").write_bytes(Path(mixed).read_bytes())
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="mixed")
        with pytest.raises(Exception, match="Failed to instantiate"):
            fmu.instantiate()
        assert "contact_side must be the left wheels then" in capsys.readouterr().out
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
