"""Generated rigid-body dynamics: Lagrange vs Kane, symbolic checks, Pinocchio RNEA reference."""

from __future__ import annotations

import numpy as np
import pytest

from heeltoe_dynamics import codegen, rigid_body
from heeltoe_dynamics.parameters import LINK_NAMES, METHODS, parameter_names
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


def random_robots(count: int, seed: int) -> np.ndarray:
    """Parameter vectors (``parameter_names`` order) of made-up robots: every mass and inertia in
    0.1-10, g in 1-20, every CoM offset, joint origin and foot point anywhere in +-0.5 m."""
    rng = np.random.default_rng(seed)
    names = parameter_names()
    robots = rng.uniform(-0.5, 0.5, (count, len(names)))
    for index, name in enumerate(names):
        if name.startswith(("m_", "I_")):
            robots[:, index] = rng.uniform(0.1, 10.0, count)
        elif name == "g":
            robots[:, index] = rng.uniform(1.0, 20.0, count)
    return robots


def test_equations_have_the_structure_of_a_free_planar_body() -> None:
    """Checked on each derivation's generated code (the symbolic equations as codegen prints them,
    regenerated whenever the derivation changes) at random states of made-up robots, so for any
    robot, not only the shipped one: M symmetric, its hip-translation block the total mass times
    the identity, gravity zero along x and total mass times g along z, nothing depending on the
    hip position (shifted by up to 50 m, bit for bit the same), gravity the bias at rest."""
    names = parameter_names()
    masses = [names.index(f"m_{link}") for link in LINK_NAMES]
    q, qd, _ = random_states(20, seed=7)
    moved = q.copy()
    moved[:, 6:8] += np.random.default_rng(8).uniform(-50.0, 50.0, (len(q), 2))
    for method in METHODS:
        code = codegen.load_generated(f"dynamics_{method}")
        for p in random_robots(5, seed=9):
            total_mass, g = p[masses].sum(), p[names.index("g")]
            mass_matrix, bias, gravity = code.mass_matrix(q, p), code.bias_forces(q, qd, p), code.gravity_forces(q, p)
            rounding = 1e-13 * np.abs(mass_matrix).max()
            np.testing.assert_allclose(mass_matrix, mass_matrix.transpose(0, 2, 1), rtol=0.0, atol=rounding)
            np.testing.assert_allclose(mass_matrix[:, 6:8, 6:8], np.broadcast_to(total_mass * np.eye(2), (len(q), 2, 2)),
                                       rtol=0.0, atol=rounding)
            np.testing.assert_allclose(gravity[:, 6:8], np.broadcast_to([0.0, total_mass * g], (len(q), 2)),
                                       rtol=0.0, atol=1e-13 * total_mass * g)
            np.testing.assert_array_equal(code.mass_matrix(moved, p), mass_matrix)
            np.testing.assert_array_equal(code.bias_forces(moved, qd, p), bias)
            np.testing.assert_allclose(code.bias_forces(q, np.zeros_like(qd), p), gravity,
                                       rtol=0.0, atol=1e-13 * np.abs(gravity).max())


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


@pytest.mark.slow  # generates the kinematics module afresh (sympy)
def test_generated_code_is_cached_per_derivation_version(tmp_path, monkeypatch) -> None:
    """A fresh generation into an empty cache writes the module under its derivation key, with no
    temporary file left, byte for byte the session's module (which every other test runs)."""
    session_module = codegen.load_generated("kinematics")
    session_path = codegen.generated_module_path("kinematics")
    monkeypatch.setenv(codegen.CACHE_ENV_VAR, str(tmp_path))
    path = codegen.generated_module_path("kinematics")
    assert path.parent == tmp_path and path.name == session_path.name
    assert codegen.cache_key("dynamics_lagrange") != codegen.cache_key("dynamics_kane")
    module = codegen.load_generated("kinematics")
    assert module is not session_module and module.__file__ == str(path)
    assert path.exists() and not list(tmp_path.glob("*.tmp"))
    assert path.read_bytes() == session_path.read_bytes()


def test_every_listed_generated_module_loads_with_the_functions_rigid_body_calls() -> None:
    """codegen.GENERATED_MODULES names each module rigid_body loads (the kinematics, each method's
    dynamics and fused pass), and each loads with the functions rigid_body calls on it; a name
    not in the list is refused before any derivation."""
    called = {"kinematics": ("contact_kinematics", "link_kinematics"),
              **{f"dynamics_{method}": ("mass_matrix", "bias_forces", "gravity_forces", "inverse_dynamics")
                 for method in METHODS},
              **{f"evaluation_{method}": ("motion_terms",) for method in METHODS}}
    assert sorted(codegen.GENERATED_MODULES) == sorted(called)
    for name, functions in called.items():
        module = codegen.load_generated(name)
        assert all(callable(getattr(module, function)) for function in functions), name
    with pytest.raises(ValueError, match="unknown generated module 'dynamics_newton'"):
        codegen.load_generated("dynamics_newton")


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


def test_the_fused_pass_gives_the_separate_kernels_numbers_bit_for_bit() -> None:
    """``motion_terms`` (one generated loop put together from the three kernels) against
    ``contact_kinematics``, ``link_kinematics`` and ``inverse_dynamics`` run separately, for
    every method, at random states of the shipped robot and of made-up ones: identical bytes,
    since each output must be the same expression evaluated in the same order."""
    q, qd, qdd = random_states(300, seed=11)
    for method in METHODS:
        for p in [rigid_body._parameters(MODEL), *random_robots(3, seed=12)]:
            fused = codegen.load_generated(f"evaluation_{method}").motion_terms(q, qd, qdd, p)
            kinematics = codegen.load_generated("kinematics")
            position, jacobian, _, pitch, pitch_jacobian = kinematics.contact_kinematics(q, qd, p)
            separate = (position, jacobian, pitch, pitch_jacobian, *kinematics.link_kinematics(q, qd, qdd, p),
                        codegen.load_generated(f"dynamics_{method}").inverse_dynamics(q, qd, qdd, p))
            assert len(fused) == len(separate) == 9
            for ours, reference in zip(fused, separate):
                assert ours.shape == reference.shape and ours.tobytes() == reference.tobytes(), method
    contact, links, forces = rigid_body.motion_terms(MODEL, q, qd, qdd)
    assert contact.jdot_qd is None
    np.testing.assert_array_equal(forces, rigid_body.inverse_dynamics(MODEL, q, qd, qdd))
    np.testing.assert_array_equal(links.pitch_acceleration, rigid_body.link_kinematics(MODEL, q, qd, qdd).pitch_acceleration)
