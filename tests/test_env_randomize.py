"""Domain randomization: empirical distributions match the spec; apply writes the right fields."""

import copy
import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from quadjax.env import randomize
from quadjax.env.config import PAYLOAD_BOX_M, RandomizeConfig
from quadjax.model import spot as spot_model

N = 20_000


@pytest.fixture(scope="module")
def setup():
    model = spot_model.load_model()
    index = spot_model.SpotIndex.from_model(model)
    return model, index, randomize.DomainTargets.from_model(model, index)


@pytest.fixture(scope="module")
def draws(setup):
    _, _, targets = setup
    keys = jax.random.split(jax.random.PRNGKey(0), N)
    params = jax.jit(jax.vmap(lambda k: randomize.draw(k, RandomizeConfig(), targets)))(keys)
    return jax.tree.map(np.asarray, params)


def test_targets_cover_the_robot(setup):
    model, index, targets = setup
    assert len(targets.link_body_ids) == 13  # base + 4 × (hip, upper leg, lower leg)
    assert targets.link_mass.sum() == pytest.approx(model.body_mass.sum())
    assert index.floor_geom_id in targets.friction_geom_ids
    assert set(index.foot_geom_ids) <= set(targets.friction_geom_ids)


def test_joint_friction_scale_is_uniform_15_percent(draws):
    x = draws.joint_friction_scale
    assert x.shape == (N, 12)
    assert x.min() >= 0.85 and x.max() <= 1.15
    assert x.min() < 0.851 and x.max() > 1.149
    assert x.mean() == pytest.approx(1.0, abs=2e-3)
    quarters = np.histogram(x, bins=4, range=(0.85, 1.15))[0] / x.size
    np.testing.assert_allclose(quarters, 0.25, atol=0.01)


def test_link_mass_scale_is_clipped_gaussian(draws):
    x = draws.link_mass_scale
    assert x.shape == (N, 13)
    assert x.min() >= 0.9 - 1e-7 and x.max() <= 1.1 + 1e-7
    assert x.mean() == pytest.approx(1.0, abs=1e-3)
    # N(1, 0.05²) clipped at ±2σ: P(at a bound) = 2·(1 − Φ(2)) = 4.55 %.
    at_bound = np.mean(np.isclose(np.abs(x - 1.0), 0.1, atol=1e-6))
    assert at_bound == pytest.approx(0.0455, abs=0.005)
    inside = x[np.abs(x - 1.0) < 0.05]  # within 1σ: 68.3 %
    assert inside.size / x.size == pytest.approx(0.683, abs=0.01)


def test_ground_friction_is_log_uniform(draws):
    mu = draws.ground_friction
    assert mu.shape == (N,)
    assert mu.min() >= 0.4 and mu.max() <= 1.2
    # log-uniform: the log is uniform, and the mean is (b − a) / ln(b / a) = 0.7282.
    logs = np.log(mu)
    quarters = np.histogram(logs, bins=4, range=(np.log(0.4), np.log(1.2)))[0] / N
    np.testing.assert_allclose(quarters, 0.25, atol=0.015)
    assert mu.mean() == pytest.approx(0.8 / np.log(3.0), abs=0.005)
    assert np.median(mu) == pytest.approx(np.sqrt(0.4 * 1.2), abs=0.01)  # not (0.4 + 1.2) / 2


def test_draws_are_independent_across_parameters(draws):
    a = draws.link_mass_scale[:, 0]
    b = draws.ground_friction
    c = draws.joint_friction_scale[:, 0]
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.03 and abs(np.corrcoef(b, c)[0, 1]) < 0.03


def test_standing_com_height_follows_the_masses(setup, draws):
    _, index, targets = setup
    assert randomize.standing_com_height(np.ones(13), targets) == pytest.approx(
        index.nominal_com_height, abs=1e-6
    )
    heavy_base = np.ones(13)
    heavy_base[0] = 1.1  # the base sits above the leg links: heavier base, higher COM
    assert randomize.standing_com_height(heavy_base, targets) > index.nominal_com_height
    # Hand check: shift = Σ s m z / Σ s m − Σ m z / Σ m.
    m, z = targets.link_mass, targets.link_home_com_z
    expected = index.nominal_com_height + (
        np.sum(heavy_base * m * z) / np.sum(heavy_base * m) - np.sum(m * z) / np.sum(m)
    )
    assert randomize.standing_com_height(heavy_base, targets) == pytest.approx(expected, abs=1e-6)
    spread = draws.com_height - index.nominal_com_height
    assert 0 < np.abs(spread).max() < 0.01  # a few mm: masses shift the standing COM a little


def test_standing_height_follows_the_ground_only_where_asked(setup):
    model, index, targets = setup
    ones = np.ones(13)
    assert targets.rest_com_dz is None  # off by default: the friction changes nothing
    assert randomize.standing_com_height(ones, targets, None, 0.35) == pytest.approx(
        index.nominal_com_height, abs=1e-6
    )
    ground = randomize.DomainTargets.from_model(model, index, ground_rest=True)
    mu, dz = ground.rest_friction, ground.rest_com_dz
    assert dz[mu == 1.0] == 0.0  # the model's own ground is the nominal height
    at = dict(zip(mu.tolist(), dz.tolist(), strict=True))
    # Pyramidal cones: the higher μ, the deeper the feet sink at rest (measured 1.4 mm between
    # μ 0.35 and 1); the table is that, not noise.
    assert 0.0005 < at[0.35] < 0.003 and 0.0005 < at[0.6] - at[1.5]
    assert np.all(np.diff(dz[mu >= 0.35]) < 0)
    height = randomize.standing_com_height(ones, ground, None, 0.35)
    assert height - index.nominal_com_height == pytest.approx(at[0.35], abs=1e-6)
    between = randomize.standing_com_height(ones, ground, None, 0.7)
    assert height > between > index.nominal_com_height + at[0.8]  # interpolated
    # A payload scales the shift with the total mass (as measured: 0.054″ → 0.080″ with 14 kg).
    payload = np.array([14.0, 0.0, 0.0, 0.0])
    shift = randomize.standing_com_height(ones, ground, payload, 0.35) - (
        randomize.standing_com_height(ones, ground, payload)
    )
    total = targets.link_mass.sum()
    assert shift == pytest.approx(at[0.35] * (total + 14.0) / total, rel=1e-4)


def test_disabled_gives_nominal_parameters(setup):
    model, index, targets = setup
    p = randomize.draw(jax.random.PRNGKey(1), RandomizeConfig(enabled=False), targets)
    np.testing.assert_array_equal(p.joint_friction_scale, 1.0)
    np.testing.assert_array_equal(p.link_mass_scale, 1.0)
    assert float(p.ground_friction) == pytest.approx(model.geom_friction[index.floor_geom_id, 0])
    assert float(p.com_height) == pytest.approx(index.nominal_com_height)


def test_apply_writes_exactly_the_randomized_fields(setup):
    model, index, targets = setup
    mx = mjx.put_model(model)
    params = randomize.DomainParams(
        joint_friction_scale=jnp.linspace(0.9, 1.1, 12),
        link_mass_scale=jnp.linspace(0.92, 1.08, 13),
        ground_friction=jnp.asarray(0.5),
        com_height=jnp.asarray(0.42),
    )
    out = randomize.apply(mx, params, targets)
    links = targets.link_body_ids
    fl = np.array(model.dof_frictionloss)
    fl[index.dof_adr] *= np.linspace(0.9, 1.1, 12)
    np.testing.assert_allclose(out.dof_frictionloss, fl, rtol=1e-6)
    mass = np.array(model.body_mass)
    mass[links] *= np.linspace(0.92, 1.08, 13)
    np.testing.assert_allclose(out.body_mass, mass, rtol=1e-6)
    inertia = np.array(model.body_inertia)
    inertia[links] *= np.linspace(0.92, 1.08, 13)[:, None]
    np.testing.assert_allclose(out.body_inertia, inertia, rtol=1e-6)
    friction = np.array(model.geom_friction)
    friction[targets.friction_geom_ids, 0] = 0.5
    np.testing.assert_allclose(out.geom_friction, friction, rtol=1e-6)
    assert friction[index.floor_geom_id, 0] == 0.5 and model.dof_frictionloss[index.dof_adr[0]] > 0
    np.testing.assert_array_equal(out.body_pos, mx.body_pos)  # untouched fields stay nominal


def test_apply_vmaps_into_a_batch_of_models(setup, draws):
    model, _, targets = setup
    mx = mjx.put_model(model)
    batch = jax.tree.map(lambda x: jnp.asarray(x[:8]), draws)
    models = jax.vmap(randomize.apply, in_axes=(None, 0, None))(mx, batch, targets)
    assert models.body_mass.shape == (8, model.nbody)
    assert len(np.unique(np.asarray(models.body_mass[:, 1]))) == 8


def test_apply_mujoco_matches_apply(setup, draws):
    model, index, targets = setup
    params = jax.tree.map(lambda x: jnp.asarray(x[3]), draws)
    plain = copy.deepcopy(model)
    randomize.apply_mujoco(plain, model, params, targets)
    out = randomize.apply(mjx.put_model(model), params, targets)
    for name in ("dof_frictionloss", "body_mass", "body_inertia", "geom_friction"):
        np.testing.assert_allclose(getattr(plain, name), getattr(out, name), rtol=1e-6)
    # MuJoCo's subtree_com (the reward's COM) is the mass-weighted mean of the randomized links,
    # and the drawn standing height moved with it from the nominal one.
    data = mujoco.MjData(plain)
    data.qpos[:] = index.home_qpos
    mujoco.mj_forward(plain, data)
    links = targets.link_body_ids
    z = data.xipos[links, 2]
    com = np.sum(plain.body_mass[links] * z) / plain.body_mass[links].sum()
    assert data.subtree_com[index.base_body_id, 2] == pytest.approx(com, abs=1e-9)
    nominal = np.sum(model.body_mass[links] * z) / model.body_mass[links].sum()
    expected = index.nominal_com_height + com - nominal
    assert float(params.com_height) == pytest.approx(expected, abs=1e-6)
    assert abs(com - nominal) > 1e-5


# ---------------------------------------------------------------------------------------- MARGINS

MARGINS = RandomizeConfig(motor_strength_range=(0.7, 1.1), payload_mass_range=(2.0, 14.0),
                          payload_com_offset=0.05)  # fmt: skip


def _draws(targets, seed: int, **changes):
    """4000 draws of ``MARGINS`` with ``changes``, those of ``MARGINS`` itself and of ``MARGINS``
    without a payload, from the same keys: (changed, full, bare)."""
    keys = jax.random.split(jax.random.PRNGKey(seed), 4000)
    draw = jax.vmap(lambda k, c: randomize.draw(k, c, targets), in_axes=(0, None))
    changed = dataclasses.replace(MARGINS, **changes)
    bare = dataclasses.replace(MARGINS, payload_mass_range=(0.0, 0.0))
    return draw(keys, changed), draw(keys, MARGINS), draw(keys, bare)


def test_margins_are_off_by_default_and_keep_the_table2_stream(setup):
    _, _, targets = setup
    key = jax.random.PRNGKey(5)
    plain = randomize.draw(key, RandomizeConfig(), targets)
    assert plain.motor_strength is None and plain.payload is None
    more = randomize.draw(key, MARGINS, targets)
    for name in ("joint_friction_scale", "link_mass_scale", "ground_friction"):
        np.testing.assert_array_equal(getattr(more, name), getattr(plain, name))
    assert MARGINS.table2() == RandomizeConfig()
    off = randomize.draw(key, dataclasses.replace(MARGINS, enabled=False), targets)
    assert off.motor_strength is None and off.payload is None


def test_margin_draws_are_uniform_in_their_ranges(setup):
    _, _, targets = setup
    keys = jax.random.split(jax.random.PRNGKey(2), 4000)
    p = jax.vmap(lambda k: randomize.draw(k, MARGINS, targets))(keys)
    s, payload = np.asarray(p.motor_strength), np.asarray(p.payload)
    m, d = payload[:, 0], payload[:, 1:]
    assert s.min() >= 0.7 and s.max() <= 1.1 and s.mean() == pytest.approx(0.9, abs=0.01)
    assert m.min() >= 2.0 and m.max() <= 14.0 and m.mean() == pytest.approx(8.0, abs=0.2)
    assert np.abs(d).max() <= 0.05 and np.abs(d).max() > 0.049
    assert abs(np.corrcoef(s, m)[0, 1]) < 0.05
    # A payload raises the standing COM height target when it sits above the whole-body COM.
    high = np.asarray(p.com_height)[d[:, 2] > 0.04].mean()
    low = np.asarray(p.com_height)[d[:, 2] < -0.04].mean()
    assert high > low


def test_margin_share_gives_the_rest_the_nominal_robot(setup):
    p, full, bare = _draws(setup[2], 3, margin_share=0.3)
    s, payload = np.asarray(p.motor_strength), np.asarray(p.payload)
    nominal = s == 1.0
    # One draw decides both: a nominal episode has strength 1 and no payload at all.
    assert nominal.mean() == pytest.approx(0.7, abs=0.03)
    assert np.all(payload[nominal] == 0.0) and np.all(payload[~nominal, 0] >= 2.0)
    # The others keep the full run's draws, and the Table 2 draws are untouched.
    np.testing.assert_array_equal(s[~nominal], np.asarray(full.motor_strength)[~nominal])
    np.testing.assert_array_equal(np.asarray(p.link_mass_scale), np.asarray(full.link_mass_scale))
    # The nominal episodes' COM target is the unloaded robot's.
    np.testing.assert_allclose(
        np.asarray(p.com_height)[nominal], np.asarray(bare.com_height)[nominal], atol=1e-6
    )
    with pytest.raises(ValueError, match="margin_share"):
        dataclasses.replace(MARGINS, margin_share=1.5)


def test_payload_share_unloads_some_episodes_and_keeps_every_strength(setup):
    p, full, bare = _draws(setup[2], 4, payload_share=0.4)
    payload = np.asarray(p.payload)
    unloaded = payload[:, 0] == 0.0
    assert unloaded.mean() == pytest.approx(0.6, abs=0.03)
    # The loaded episodes keep the full run's payloads; every episode keeps its strength draw.
    np.testing.assert_array_equal(payload[~unloaded], np.asarray(full.payload)[~unloaded])
    np.testing.assert_array_equal(np.asarray(p.motor_strength), np.asarray(full.motor_strength))
    assert np.asarray(p.motor_strength)[unloaded].min() < 0.75  # weak motors without a payload
    # Independent of the strength draw, and the unloaded episodes' COM target is the bare robot's.
    assert abs(np.corrcoef(np.asarray(p.motor_strength), unloaded)[0, 1]) < 0.05
    np.testing.assert_allclose(
        np.asarray(p.com_height)[unloaded], np.asarray(bare.com_height)[unloaded], atol=1e-6
    )
    with pytest.raises(ValueError, match="payload_share"):
        dataclasses.replace(MARGINS, payload_share=-0.1)


def test_motor_strength_scales_gains_and_limits_in_mjx_as_in_mujoco(setup):
    model, index, targets = setup
    params = randomize.nominal_params(targets).replace(motor_strength=jnp.asarray(0.75))
    out = randomize.apply(mjx.put_model(model), params, targets)
    plain = copy.deepcopy(model)
    randomize.apply_mujoco(plain, model, params, targets)
    ids = index.actuator_ids
    np.testing.assert_allclose(out.actuator_gainprm[ids, 0], 0.75 * model.actuator_gainprm[ids, 0])
    np.testing.assert_allclose(out.actuator_forcerange[ids], 0.75 * model.actuator_forcerange[ids])
    for name in ("actuator_gainprm", "actuator_biasprm", "actuator_forcerange", "jnt_actfrcrange"):
        np.testing.assert_allclose(getattr(out, name), getattr(plain, name), rtol=1e-6)
    assert not np.allclose(plain.actuator_biasprm, model.actuator_biasprm)


def test_payload_equals_a_welded_box_body(setup):
    """The payload written into the base is, for the dynamics, a box body welded to it: the
    joint-space inertia matrix at home matches one compiled with such a body (an offset along one
    axis, where the diagonal inertia is exact)."""
    model, index, targets = setup
    mass, offset = 12.0, np.array([0.0, 0.04, 0.0])
    payload = jnp.asarray([mass, *offset], jnp.float32)
    params = randomize.nominal_params(targets).replace(payload=payload)
    plain = copy.deepcopy(model)
    randomize.apply_mujoco(plain, model, params, targets)

    spec = mujoco.MjSpec.from_file(str(spot_model.SCENE_XML))
    base = spec.body(model.body(index.base_body_id).name)
    x, y, z = np.square(PAYLOAD_BOX_M)
    base.add_body(pos=model.body_ipos[index.base_body_id] + offset, ipos=np.zeros(3),
                  iquat=[1.0, 0.0, 0.0, 0.0], explicitinertial=True, mass=mass,
                  inertia=mass * np.array([y + z, x + z, x + y]) / 12.0)  # fmt: skip
    welded = spec.compile()
    welded.opt.timestep = model.opt.timestep

    def mass_matrix(m):
        d = mujoco.MjData(m)
        d.qpos[:] = index.home_qpos
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        return full, d.subtree_com[index.base_body_id].copy()

    (m_ours, com_ours), (m_ref, com_ref) = mass_matrix(plain), mass_matrix(welded)
    np.testing.assert_allclose(m_ours, m_ref, rtol=2e-5, atol=2e-6)
    np.testing.assert_allclose(com_ours, com_ref, atol=1e-6)
    assert plain.body_mass.sum() == pytest.approx(model.body_mass.sum() + mass)
    # MJX writes the same numbers.
    out = randomize.apply(mjx.put_model(model), params, targets)
    for name in ("body_mass", "body_ipos", "body_inertia"):
        np.testing.assert_allclose(getattr(out, name), getattr(plain, name), rtol=1e-6, atol=1e-7)
