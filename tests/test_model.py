from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
import trimesh

from quadsim import geometry
from quadsim import model as qmodel
from quadsim.params import JOINT_ROLES, JOINTS, LEGS, MODELS_DIR, RobotParams


def test_committed_files_match_generator(params):
    for rel, data in qmodel.generated_files(params).items():
        path = MODELS_DIR / rel
        assert path.is_file(), f"{rel} missing: run scripts/build_model.py"
        assert path.read_bytes() == data, f"{rel} is stale: run scripts/build_model.py"


def test_robot_file_compiles_alone():
    m = mujoco.MjModel.from_xml_path(str(MODELS_DIR / qmodel.ROBOT_FILE))
    assert m.nu == 12


def test_mass(scene):
    assert sum(scene.body_mass) == pytest.approx(25.4, abs=1e-3)


def test_trunk_dimensions(scene):
    size = scene.geom("trunk_collision").size
    np.testing.assert_allclose(2 * size[:2], [0.550, 0.230], atol=1e-9)


@pytest.mark.parametrize("leg", LEGS)
def test_link_lengths(scene, leg):
    assert -scene.body(f"{leg}_calf").pos[2] == pytest.approx(0.200, abs=1e-9)
    assert -scene.site(f"{leg}_foot").pos[2] == pytest.approx(0.200, abs=1e-9)
    assert scene.geom(f"{leg}_foot_collision").pos[2] == pytest.approx(-0.200, abs=1e-9)


def test_joint_axes_follow_the_paper(scene):
    for leg in LEGS:
        np.testing.assert_array_equal(scene.joint(f"{leg}_abduction").axis, [1, 0, 0])
        np.testing.assert_array_equal(scene.joint(f"{leg}_hip").axis, [0, 1, 0])
        np.testing.assert_array_equal(scene.joint(f"{leg}_knee").axis, [0, 1, 0])


def test_names_and_classes(scene):
    spec = mujoco.MjSpec.from_file(str(MODELS_DIR / qmodel.ROBOT_FILE))
    joints = {j.name: j for j in spec.joints}
    for name in JOINTS:
        assert name in joints
        act = spec.actuator(name)
        assert act is not None and act.target == name
        assert act.classname.name == joints[name].classname.name == name.split("_", 1)[1]
    for body in spec.bodies[1:]:
        assert body.name, "every body is named"
    for sensor in spec.sensors:
        assert sensor.name
    for leg in LEGS:
        assert scene.site(f"{leg}_foot") is not None
    names = {scene.sensor(i).name for i in range(scene.nsensor)}
    for joint in JOINTS:
        assert {f"{joint}_pos", f"{joint}_vel", f"{joint}_torque"} <= names
    assert {f"{leg}_foot_force" for leg in LEGS} <= names
    assert {"trunk_pos", "trunk_quat", "trunk_linvel", "trunk_angvel"} <= names
    assert scene.body("trunk").id == 1


def test_torque_sensor_is_joint_actuator_force(scene):
    for joint in JOINTS:
        s = scene.sensor(f"{joint}_torque")
        assert s.type[0] == mujoco.mjtSensor.mjSENS_JOINTACTFRC
        assert s.objid[0] == scene.joint(joint).id


def test_inertials_are_explicit_and_from_trimesh(prototype):
    m = prototype.spec.compile()
    calf = prototype.links["calf"]
    np.testing.assert_allclose(m.body("FL_calf").ipos, calf.com, atol=1e-12)
    evals = np.sort(np.linalg.eigvalsh(calf.inertia))
    np.testing.assert_allclose(np.sort(m.body("FL_calf").inertia), evals, rtol=1e-9)


def test_user_mesh_changes_inertia(tmp_path, params):
    box = trimesh.creation.box(extents=(0.04, 0.04, 0.2))
    box.apply_translation([0, 0, -0.1])
    path = tmp_path / "thigh.stl"
    path.write_bytes(geometry.stl_bytes(box))
    p = dataclasses.replace(params, meshes={"thigh": str(path)})
    m = qmodel.build(p).spec.compile()
    mass = params.mass.thigh
    ixx = mass * (0.04**2 + 0.2**2) / 12
    np.testing.assert_allclose(
        sorted(m.body("FL_thigh").inertia), sorted([ixx, ixx, mass * 0.0032 / 12]), rtol=0.01
    )


def _settle(model: mujoco.MjModel, seconds: float) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_step(model, data, nstep=int(seconds / model.opt.timestep))
    return data


def test_stands_at_table1_height(scene, params):
    data = _settle(scene, 1.0)
    top = data.xpos[scene.body("trunk").id][2] + params.body.height / 2
    assert top == pytest.approx(0.520, abs=0.003)
    # All four feet carry the weight.
    forces = [data.sensor(f"{leg}_foot_force").data[0] for leg in LEGS]
    assert sum(forces) == pytest.approx(25.4 * 9.81, rel=0.01)


def test_random_servo_targets_raise_no_warning(scene):
    rng = np.random.default_rng(0)
    data = mujoco.MjData(scene)
    mujoco.mj_resetDataKeyframe(scene, data, scene.key("home").id)
    lo, hi = scene.actuator_ctrlrange[:, 0], scene.actuator_ctrlrange[:, 1]
    steps = int(2.0 / scene.opt.timestep)
    for k in range(steps):
        if k % 200 == 0:  # a new target every 0.1 s
            data.ctrl[:] = rng.uniform(0.5 * lo, 0.5 * hi)
        mujoco.mj_step(scene, data)
    assert all(w.number == 0 for w in data.warning)
    assert np.all(np.isfinite(data.qpos))


def test_servo_gains_follow_frequency(prototype):
    p: RobotParams = prototype.params
    omega = 2 * np.pi * p.servo.frequency_hz
    for i, role in enumerate(JOINT_ROLES):
        kp, kv = prototype.servo_gains[role]
        inertia = prototype.servo_inertia[role]
        assert kp == pytest.approx(inertia * omega**2)
        assert kv == pytest.approx(2 * p.servo.damping_ratio * inertia * omega)
        m = prototype.spec.compile()
        act = m.actuator(f"FL_{role}")
        assert act.gainprm[0] == pytest.approx(kp)
        assert act.forcerange[1] == p.servo.torque_limit[i]


def test_rotor_inertia_becomes_armature_and_servo_load(params):
    rotor = (0.02, 0.2, 0.05)
    p = params.replace(servo=dataclasses.replace(params.servo, rotor_inertia=rotor))
    bare, loaded = qmodel.build(params), qmodel.build(p)
    model = qmodel.compile_scene(p)
    np.testing.assert_allclose(qmodel.rotor_inertia(model), np.tile(rotor, 4))
    for k, role in enumerate(JOINT_ROLES):
        kv = loaded.servo_gains[role][1]
        dof = model.joint(f"FR_{role}").dofadr[0]
        assert model.dof_armature[dof] == pytest.approx(rotor[k] + p.sim.timestep * kv)
        # The servo moves the rotor too: its gains are set on the load inertia plus J.
        assert loaded.servo_inertia[role] == pytest.approx(bare.servo_inertia[role] + rotor[k])
    assert np.all(qmodel.rotor_inertia(qmodel.load_scene()) == 0.0)


def test_rotors_selected_file_holds_the_catalogue_drives():
    """models/rotors_selected.toml simulates the rotors docs/drives.md names."""
    from quadsim.drives import load_catalogue
    from quadsim.params import load_params

    rotor = load_params(MODELS_DIR / "rotors_selected.toml").servo.rotor_inertia
    j = {d.id: d.reflected_inertia_kgm2 for d in load_catalogue().drives()}
    abduction = next(k for k in j if "ak80_64" in k)
    knee = next(k for k in j if "ak10_9" in k)
    assert rotor == pytest.approx(
        (j[abduction], j["kollmorgen_tbm_6013_a+apex_af060_r50"], j[knee]), rel=1e-6
    )
