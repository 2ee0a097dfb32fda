"""Generated rigid-body dynamics: Lagrange vs Kane, symbolic checks, Pinocchio RNEA reference."""

from __future__ import annotations

import numpy as np
import pytest

from heeltoe_dynamics import codegen, rigid_body
from heeltoe_dynamics.parameters import LINK_NAMES, METHODS, parameter_vector
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_testing.pinocchio_reference import PinocchioReference

MODEL = load_robot_model()


def random_states(count: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.0, 1.0, (count, 9))
    q[:, 6:8] += [0.3, 0.8]
    return q, rng.normal(0.0, 2.0, (count, 9)), rng.normal(0.0, 5.0, (count, 9))


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def test_lagrange_and_kane_agree_at_random_states() -> None:
    q, qd, _ = random_states(200)
    for name, function, arguments in [
        ("M", rigid_body.mass_matrix, (q,)),
        ("C+G", rigid_body.bias_forces, (q, qd)),
        ("G", rigid_body.gravity_forces, (q,)),
    ]:
        lagrange = function(MODEL, *arguments, method="lagrange")
        kane = function(MODEL, *arguments, method="kane")
        assert relative_error(lagrange, kane) < 1e-10, name


@pytest.mark.slow  # derives both methods' equations with sympy (1-2 min)
def test_symbolic_equations_have_the_structure_of_a_free_planar_body() -> None:
    import sympy as sp

    from heeltoe_dynamics.derivation import derive_equations, plain_symbols

    symbols = plain_symbols()
    p = symbols.parameters
    total_mass = sum(p[f"m_{link}"] for link in LINK_NAMES)
    for method in METHODS:
        equations = derive_equations(method, symbols)
        mass_matrix = equations.mass_matrix
        assert sp.expand(mass_matrix - mass_matrix.T) == sp.zeros(9, 9), method
        assert sp.expand(mass_matrix[6, 6] - total_mass) == 0
        assert sp.expand(mass_matrix[7, 7] - total_mass) == 0
        assert sp.expand(mass_matrix[6, 7]) == 0
        assert sp.expand(equations.gravity[6]) == 0
        assert sp.expand(equations.gravity[7] - total_mass * p["g"]) == 0
        # Translation invariance: nothing depends on the hip position.
        coordinates = set(symbols.q[6:8])
        assert not (mass_matrix.free_symbols | equations.bias.free_symbols) & coordinates
        assert not equations.gravity.free_symbols & set(symbols.qd)


def test_bias_is_quadratic_in_rates_and_mass_matrix_positive_definite() -> None:
    q, qd, qdd = random_states(50, seed=2)
    coriolis = rigid_body.coriolis_forces(MODEL, q, qd)
    np.testing.assert_allclose(rigid_body.coriolis_forces(MODEL, q, 2.0 * qd), 4.0 * coriolis, rtol=1e-10, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(rigid_body.mass_matrix(MODEL, q)) > 0.0)
    for method in METHODS:
        direct = rigid_body.inverse_dynamics(MODEL, q, qd, qdd, method=method)
        composed = np.einsum("nij,nj->ni", rigid_body.mass_matrix(MODEL, q, method), qdd)
        composed += rigid_body.bias_forces(MODEL, q, qd, method)
        assert relative_error(direct, composed) < 1e-12


@pytest.fixture(scope="module")
def reference() -> PinocchioReference:
    pytest.importorskip("pinocchio")
    return PinocchioReference(MODEL)


def test_inverse_dynamics_matches_pinocchio_rnea(reference) -> None:
    q, qd, qdd = random_states(100, seed=3)
    expected = reference.rnea(q, qd, qdd)
    for method in METHODS:
        ours = rigid_body.inverse_dynamics(MODEL, q, qd, qdd, method=method)
        assert relative_error(ours, expected) < 1e-8, method


def test_foot_point_kinematics_match_pinocchio_frames(reference) -> None:
    pinocchio, model, data, index = reference.pinocchio, reference.model, reference.data, reference.index
    q, qd, _ = random_states(20, seed=4)
    kinematics = rigid_body.contact_kinematics(MODEL, q, qd)
    world = pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for k in range(len(q)):
        pin_q, pin_v = reference.to_pinocchio(q[k]), reference.to_pinocchio(qd[k])
        pinocchio.forwardKinematics(model, data, pin_q, pin_v, np.zeros(9))
        pinocchio.computeJointJacobians(model, data, pin_q)
        pinocchio.updateFramePlacements(model, data)
        for s, side in enumerate(("right", "left")):
            for c, point in enumerate(("sole", "heel", "toe")):
                frame = model.getFrameId(f"{side}_{point}")
                position = data.oMf[frame].translation[[0, 2]]
                jacobian = pinocchio.getFrameJacobian(model, data, frame, world)[:, index]
                drift = pinocchio.getFrameClassicalAcceleration(model, data, frame, world).linear[[0, 2]]
                np.testing.assert_allclose(kinematics.position[k, s, c], position, atol=1e-12)
                np.testing.assert_allclose(kinematics.jacobian[k, s, c], jacobian[[0, 2]], atol=1e-12)
                np.testing.assert_allclose(kinematics.jdot_qd[k, s, c], drift, atol=1e-10)
                np.testing.assert_allclose(kinematics.pitch_jacobian[k, s], jacobian[4], atol=1e-12)


def test_link_kinematics_match_finite_differences() -> None:
    q0, qd0, qdd0 = random_states(5, seed=6)
    h = 1e-3
    times = np.array([-2, -1, 0, 1, 2]) * h

    def trajectory(t: float) -> np.ndarray:
        return q0 + qd0 * t + 0.5 * qdd0 * t**2

    com = np.stack([rigid_body.link_kinematics(MODEL, trajectory(t), qd0, qdd0).com for t in times])
    pitch = np.stack([rigid_body.link_kinematics(MODEL, trajectory(t), qd0, qdd0).pitch for t in times])
    stencil = np.array([-1, 16, -30, 16, -1]) / (12 * h * h)
    links = rigid_body.link_kinematics(MODEL, q0, qd0, qdd0)
    np.testing.assert_allclose(np.einsum("t,t...->...", stencil, com), links.com_acceleration, atol=1e-7)
    np.testing.assert_allclose(np.einsum("t,t...->...", stencil, pitch), links.pitch_acceleration, atol=1e-7)


@pytest.mark.slow  # generates and compiles the kinematics module afresh
def test_generated_code_is_cached_per_derivation_version(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV_VAR, str(tmp_path))
    path = codegen.generated_module_path("kinematics")
    assert path.parent == tmp_path
    assert codegen.cache_key("dynamics_lagrange") != codegen.cache_key("dynamics_kane")
    module = codegen.load_generated("kinematics")
    assert path.exists() and not list(tmp_path.glob("*.tmp"))
    q, qd, _ = random_states(3)
    np.testing.assert_array_equal(
        module.contact_kinematics(q, qd, parameter_vector(MODEL))[0], rigid_body.contact_kinematics(MODEL, q, qd).position
    )


def test_a_changed_cached_module_is_regenerated_not_imported(tmp_path, monkeypatch) -> None:
    """What is checked is the cache, so a one-line module stands in for the sympy output (the
    real generation is tested above)."""
    monkeypatch.setenv(codegen.CACHE_ENV_VAR, str(tmp_path))
    monkeypatch.setattr(codegen, "_loaded", {})
    monkeypatch.setattr(codegen, "_generate_source", lambda name: f"GENERATED = {name!r}\n")
    path = codegen.generated_module_path("kinematics")
    assert codegen.load_generated("kinematics").GENERATED == "kinematics"
    original = path.read_bytes()
    marker = tmp_path / "code_ran"
    path.write_bytes(original + f"open({str(marker)!r}, 'w')\n".encode())  # its .sha256 left as it was
    monkeypatch.setattr(codegen, "_loaded", {})
    assert codegen.load_generated("kinematics").GENERATED == "kinematics"
    assert not marker.exists() and path.read_bytes() == original
    path.with_name(path.name + ".sha256").unlink()  # no recorded hash: regenerated too
    monkeypatch.setattr(codegen, "_loaded", {})
    codegen.load_generated("kinematics")
    assert path.with_name(path.name + ".sha256").exists()


@pytest.mark.parametrize("problem", ["writable_by_others", "owned_by_another_user"])
def test_generated_code_is_not_loaded_from_a_folder_others_control(tmp_path, monkeypatch, problem) -> None:
    import os

    folder = tmp_path / "cache"
    folder.mkdir()
    if problem == "writable_by_others":
        folder.chmod(0o777)
        reason = "writable by group or others"
    else:
        if os.getuid() != 0:
            pytest.skip("only root can give a folder to another user")
        os.chown(folder, 4242, -1)
        reason = "not by this user"
    monkeypatch.setenv(codegen.CACHE_ENV_VAR, str(folder))
    monkeypatch.setattr(codegen, "_loaded", {})
    with pytest.raises(codegen.CodeCacheError, match=reason):
        codegen.load_generated("kinematics")
