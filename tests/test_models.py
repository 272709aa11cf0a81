"""The models (friction laws, systems, parameters) against analytic results."""

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import stickslip_jax as ss
from stickslip_jax import models
from stickslip_jax.numerics import hermite_extrema, point_field


def _paper(**kw):
    base = {"v0": 2.5, "T01": 30.0, "T02": 19.62} | kw
    return models.with_parameters(
        models.TwoMassBelt(), {k: jnp.asarray(v) for k, v in base.items()}
    )


def test_cubic_law_outside_band():
    w = jnp.array([0.7, -1.3])
    T0 = np.array([30.0, 19.62])
    vstar = np.array([4.0, 3.0])
    expected = T0 * np.sign(w) - 0.75 * T0 / vstar * w + 0.25 * T0 / vstar**3 * w**3
    law = models.CubicFriction(T0=jnp.asarray(T0), vstar=jnp.asarray(vstar))
    np.testing.assert_allclose(law(w), expected, rtol=1e-14)
    np.testing.assert_allclose(_paper().friction_forces(w, jnp.sign(w)), expected, rtol=1e-14)
    # v*_i is the stationary point of T_i(w) for w > 0 (dT/dw = 0), value T0i / 2.
    slope = jax.vmap(jax.grad(lambda w, T0, v: models.CubicFriction(T0, v)(w, 1.0)))
    np.testing.assert_allclose(slope(jnp.asarray(vstar), jnp.asarray(T0), jnp.asarray(vstar)), 0)
    np.testing.assert_allclose(law(jnp.asarray(vstar)), T0 / 2)


def test_other_laws_match_their_formulas():
    w = jnp.array([0.05, -0.3, 2.0])
    s = np.sign(np.asarray(w))
    aw = np.abs(np.asarray(w))
    coulomb = models.Coulomb(static=1.0, kinetic=0.4)
    np.testing.assert_allclose(coulomb(w), 0.4 * s)
    stribeck = models.Stribeck(static=1.0, kinetic=0.4, v_s=0.1, viscous=0.2)
    np.testing.assert_allclose(
        stribeck(w), s * (0.4 + 0.6 * np.exp(-((aw / 0.1) ** 2))) + 0.2 * np.asarray(w)
    )
    inverse = models.InverseVelocity(static=2.0, delta=3.0)
    np.testing.assert_allclose(inverse(w), 2.0 * s / (1 + 3.0 * aw))
    for law, limit in ((coulomb, 1.0), (stribeck, 1.0), (inverse, 2.0)):
        assert float(law.static_limit()) == limit
    # Continuous laws reach the static limit as w -> 0+.
    for law in (stribeck, inverse, models.CubicFriction(T0=5.0, vstar=2.0)):
        assert float(law(jnp.asarray(1e-12), 1.0)) == pytest.approx(float(law.static_limit()))


def test_static_friction_balances_up_to_the_limit():
    system = _paper()
    # Positions with spring forces F = (10, -25): mass 1 held, mass 2 breaks away.
    x = jnp.linalg.solve(
        jnp.array([[-(11.77 + 7.85), 7.85], [7.85, -7.85]]), jnp.array([10.0, -25.0])
    )
    q = jnp.stack([x[0], 2.5, x[1], 2.5])
    dq = point_field(system, 0.0, q, jnp.ones(2), 1e-5)
    np.testing.assert_allclose(dq[1], 0.0, atol=1e-12)  # held: no acceleration
    np.testing.assert_allclose(dq[3], (-25.0 + 19.62) / 3.0, rtol=1e-12)  # break-away
    # Coulomb: the friction drops to the kinetic level at break-away.
    one = models.with_parameters(
        models.SingleMassBelt(friction=models.Coulomb(static=1.0, kinetic=0.4)),
        {"k": jnp.asarray(1.0), "v0": jnp.asarray(0.5)},
    )
    for xx, acc in ((0.5, 0.0), (1.2, -1.2 + 0.4)):
        dq = point_field(one, 0.0, jnp.array([xx, 0.5]), jnp.ones(1), 1e-5)
        np.testing.assert_allclose(dq[1], acc, atol=1e-12)


def test_spring_forces():
    x = jnp.array([1.0, 2.0])
    np.testing.assert_allclose(
        _paper().applied_forces(0.0, x, jnp.zeros(2)), [-(11.77 + 7.85) + 2 * 7.85, 7.85 * (1 - 2)]
    )


def test_chain_of_two_wired_like_eq1_is_the_paper_system():
    chain = models.SpringBlockChain(
        2,
        v0=1.3,
        m=(4.0, 3.0),
        k_p=(11.77, 0.0),
        k_c=7.85,
        friction=(models.CubicFriction(30.0, 4.0), models.CubicFriction(19.62, 3.0)),
    )
    paper = models.TwoMassBelt(v0=1.3, T01=30.0, T02=19.62)
    matrix = models.BeltSystem(
        [[11.77 + 7.85, -7.85], [-7.85, 7.85]],
        m=(4.0, 3.0),
        v0=1.3,
        friction=(models.CubicFriction(30.0, 4.0), models.CubicFriction(19.62, 3.0)),
    )
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = jnp.asarray(rng.normal(size=4))
        stuck = jnp.asarray(rng.integers(0, 2, size=2).astype(float))
        ref = point_field(paper, 0.0, q, stuck, 1e-5)
        for other in (chain, matrix):
            np.testing.assert_allclose(point_field(other, 0.0, q, stuck, 1e-5), ref, rtol=1e-13)


def test_parameter_names_and_bounds():
    assert list(models.TwoMassBelt().parameters()) == list(ss.PARAMETER_NAMES)
    one = models.SingleMassBelt(friction=models.Stribeck(), forces=models.HarmonicForcing())
    assert list(one.parameters()) == [
        "v0", "m", "k", "c", "static", "kinetic", "v_s", "viscous", "F", "Omega", "phase",
    ]  # fmt: skip
    chain = models.SpringBlockChain(3, m=(1.0, 2.0, 3.0), k_c=(1.0, 2.0))
    names = list(chain.parameters())
    assert names[:6] == ["v0", "m_1", "m_2", "m_3", "k_c_1", "k_c_2"]
    assert {"static", "delta"} <= set(names)
    laws = (models.Coulomb(), models.Coulomb(), models.Coulomb())
    per_block = models.SpringBlockChain(3, friction=laws)
    assert {"static_1", "kinetic_3"} <= set(per_block.parameters())
    assert per_block.parameters()["kinetic_2"].at_most == "static_2"
    two_forces = models.SingleMassBelt(forces=(models.HarmonicForcing(), models.HarmonicForcing()))
    assert {"F_1", "F_2", "Omega_2"} <= set(two_forces.parameters())
    # Values: replaced and read back by name.
    changed = models.with_parameters(chain, {"m_2": 5.0, "delta": 1.5})
    assert models.parameter_values(changed)["m_2"] == 5.0
    np.testing.assert_allclose(changed.masses(), [1.0, 5.0, 3.0])
    with pytest.raises(ValueError, match="no parameter"):
        models.with_parameters(chain, {"m_4": 1.0})
    # Bounds: meaningless values are refused, physical ones (zero springs) allowed.
    models.TwoMassBelt(k1=0.0, k2=0.0, T01=0.0)
    with pytest.raises(ValueError, match="m1"):
        models.TwoMassBelt(m1=0.0)
    with pytest.raises(ValueError, match="kinetic"):
        models.Coulomb(static=0.5, kinetic=1.0)
    with pytest.raises(ValueError, match="v_s"):
        models.Stribeck(v_s=0.0)
    with pytest.raises(TypeError, match="friction"):
        models.SingleMassBelt(friction="coulomb")
    with pytest.raises(TypeError, match="forces"):
        models.SingleMassBelt(forces=[lambda t, x, v: x])
    for forces in (models.HarmonicForcing, "harmonic"):  # the class, a name: not iterated
        with pytest.raises(TypeError, match=r"`forces` must be .* got"):
            models.SingleMassBelt(forces=forces)
    with pytest.raises(TypeError, match="laws"):
        models.SpringBlockChain(3, friction=(models.Coulomb(), models.Coulomb()))
    # A force on a mass the system does not have: refused when the system is built.
    with pytest.raises(ValueError, match=r"mass=2\) acts on mass 2, but the system has 1"):
        models.SingleMassBelt(forces=models.HarmonicForcing(mass=2))
    with pytest.raises(ValueError, match="has 3 mass"):
        models.SpringBlockChain(3, forces=(models.HarmonicForcing(), models.CubicSpring(mass=4)))
    with pytest.raises(ValueError, match="has 2 mass"):
        models.BeltSystem(np.eye(2), forces=models.CubicSpring(mass=3))
    models.SpringBlockChain(3, forces=models.CubicSpring(mass=3))


class _Linear(models.AbstractFriction):
    """A user's law, as written in a notebook cell."""

    parameter_info: ClassVar = {"mu": models.ParameterInfo("friction level", "N", lower=0.0)}
    mu: float = 1.0

    def static_limit(self):
        return jnp.asarray(self.mu)

    def __call__(self, w, s=None):
        return self.mu * (jnp.sign(w) if s is None else s)


class _Pendulums(models.AbstractBeltSystem):
    """A user's system: n identical masses, each on its own spring, no coupling."""

    parameter_info: ClassVar = {
        "v0": models.ParameterInfo("belt velocity", "m s-1"),
        "k": models.ParameterInfo("spring", "N m-1", lower=0.0),
    }
    count: int = eqx.field(static=True)
    v0: float = 0.5
    k: float = 1.0
    law: models.AbstractFriction = _Linear()

    @property
    def n(self):
        return self.count

    def belt_velocity(self):
        return jnp.asarray(self.v0)

    def masses(self):
        return jnp.ones((self.count,))

    def applied_forces(self, t, x, v):
        return -self.k * x

    def explicit_time_dependence(self):
        return False

    def friction(self):
        return self.law

    def initial_state(self):
        return (0.0, 0.0) * self.count


@pytest.mark.parametrize(
    "system",
    [
        models.SpringBlockChain(3),
        models.SpringBlockChain(3, v0=1.5, m=(1.0, 2.0, 3.0), friction=models.Coulomb()),
        models.SpringBlockChain(2, friction=(models.Coulomb(), models.Stribeck()), c=0.2),
        models.SingleMassBelt(),
        models.SingleMassBelt(c=0.1, forces=models.HarmonicForcing(F=0.3, Omega=1.2)),
        models.BeltSystem([[2.0, -1.0], [-1.0, 2.0]], forces=models.CubicSpring(mass=2)),
        models.BeltSystem(np.eye(2), damping=0.1 * np.eye(2), m=(1.0, 3.0), initial=(0, 0, 1, 0)),
        models.TwoMassBelt(v0=1.0, k2=3.0),
    ],
    ids=repr,
)
def test_a_systems_repr_is_its_constructor_call(system):
    """The repr names the constructor's arguments (``n``, ``friction``), not the fields
    they are stored in (``blocks``, ``friction_law``): evaluated, it builds the same
    system (its structure, its parameter values); the defaults are left out."""
    from stickslip_jax.api._classify import system_structure

    text = repr(system)
    assert "blocks" not in text and "friction_law" not in text
    back = eval(text, {**vars(models), "np": np})
    assert type(back) is type(system)
    assert system_structure(back) == system_structure(system)
    assert models.parameter_values(back) == models.parameter_values(system)
    assert repr(models.SingleMassBelt()) == "SingleMassBelt()"
    assert repr(models.SpringBlockChain()) == "SpringBlockChain(5)"


def test_a_traced_systems_repr_shows_its_tracers():
    """Under ``jit`` (a debugging print) a parameter tuple holding a tracer is shown as
    such: only plain numbers are compared with the defaults (a tracer's ``==`` is an
    array, whose truth value would raise)."""
    shown = []

    @jax.jit
    def traced(mass):
        chain = models.with_parameters(models.SpringBlockChain(2, m=(1.0, 1.0)), {"m_1": mass})
        shown.append(repr(chain))
        return mass

    traced(2.0)
    assert shown[0].startswith("SpringBlockChain(2, m=(weak_f64[], 1.0)")


def test_the_documented_recipe_for_a_law_works():
    """``parameter_info = {...}`` without an annotation works as ``ClassVar`` does (it
    did not: a stringified AbstractClassVar made it a field); a law that forgets it is
    refused with its name."""

    class Linear(models.AbstractFriction):
        parameter_info = {"mu": models.ParameterInfo("friction level", "N", lower=0)}  # noqa: RUF012
        mu: float = 1.0

        def static_limit(self):
            return jnp.asarray(self.mu)

        def __call__(self, w, s=None):
            s = jnp.sign(w) if s is None else s
            return self.mu * s

    assert Linear(mu=2.0).mu == 2.0
    assert "mu" in models.SingleMassBelt(friction=Linear()).parameters()
    with pytest.raises(ValueError, match="mu"):
        Linear(mu=-1.0)

    class Forgotten(models.AbstractFriction):
        mu: float = 1.0

        def static_limit(self):
            return jnp.asarray(self.mu)

        def __call__(self, w, s=None):
            return self.mu * (jnp.sign(w) if s is None else s)

    with pytest.raises(TypeError, match="parameter_info"):
        Forgotten()


def test_a_users_continuous_law_declares_it():
    """A user's law with ``F_s = T(0+)`` declares ``continuous_at_breakaway``: the
    smooth path drops its plateau state and the amplitudes are the built-in law's (same
    formula); a false declaration is refused."""
    from stickslip_jax.numerics._smooth import smooth_state_size

    class MyStribeck(models.AbstractFriction):
        continuous_at_breakaway: ClassVar[bool] = True
        parameter_info: ClassVar = {"static": models.ParameterInfo("static", "N", lower=0)}
        static: float = 1.0

        def static_limit(self):
            return jnp.asarray(self.static)

        def __call__(self, w, s=None):
            s = jnp.sign(w) if s is None else s
            return s * (0.5 + 0.5 * self.static * jnp.exp(-((w / 0.2) ** 2)))

    class Wrong(MyStribeck):
        def __call__(self, w, s=None):
            return 0.9 * super().__call__(w, s)

    mine = models.SingleMassBelt(friction=MyStribeck(static=1.0))
    builtin = models.SingleMassBelt(friction=models.Stribeck(static=1.0, kinetic=0.5, v_s=0.2))
    assert smooth_state_size(mine) == 2 == smooth_state_size(builtin)
    window = {"t_end": 30.0, "t_transient": 15.0}
    np.testing.assert_allclose(
        np.asarray(ss.amplitudes(system=mine, **window)),
        np.asarray(ss.amplitudes(system=builtin, **window)),
        rtol=1e-9,
    )
    with pytest.raises(ValueError, match="declares continuous_at_breakaway"):
        ss.amplitudes(system=models.SingleMassBelt(friction=Wrong()), **window)
    assert smooth_state_size(models.SingleMassBelt(friction=_Linear())) == 3  # default


def test_users_law_and_system():
    system = _Pendulums(count=2)
    assert list(system.parameters()) == ["v0", "k", "mu"]
    # A user's law in a built-in system equals Coulomb with equal static and kinetic.
    ds = ss.classify_grid(models.SingleMassBelt(friction=_Linear(mu=1.0)), v0=np.array([0.2, 0.4]))
    ref = ss.classify_grid(
        models.SingleMassBelt(friction=models.Coulomb(static=1.0, kinetic=1.0)),
        v0=np.array([0.2, 0.4]),
    )
    np.testing.assert_array_equal(ds.amplitude.values, ref.amplitude.values)
    own = ss.classify_grid(system, mu=np.array([0.5, 1.0]))
    assert own.sizes == {"mu": 2, "oscillator": 2}
    # Identical masses from identical states: both oscillators the same.
    np.testing.assert_array_equal(own.amplitude.values[:, 0], own.amplitude.values[:, 1])
    with pytest.raises(TypeError, match="first positional argument"):
        ss.classify_grid(np.array([1.0, 2.0]))


class _OneForce(_Pendulums):
    def applied_forces(self, t, x, v):
        return -self.k * x[0]  # one force, not one per mass


class _OneMass(_Pendulums):
    def masses(self):
        return jnp.asarray(1.0)


class _ListMasses(_Pendulums):
    def masses(self):
        return [1.0] * self.count


class _Laws(_Pendulums):
    laws: tuple = (_Linear(),)

    def friction(self):
        return self.laws


class _Stiff(models.SingleMassBelt):
    """A built-in system with a parameter added, but not its ``__init__``."""

    parameter_info: ClassVar = {
        **models.SingleMassBelt.parameter_info,
        "k3": models.ParameterInfo("cubic stiffness", "N m-3"),
    }
    k3: float = 0.5


def test_a_users_system_with_wrong_shapes_is_refused():
    # Broadcast silently or failed deep inside JAX before: refused up front, naming
    # the method, by every function that takes a system.
    v0 = np.array([0.3, 0.5])
    cases = [
        (_OneForce(count=2), ValueError, r"applied_forces\(\) must return shape \(2,\)"),
        (_OneMass(count=2), ValueError, r"masses\(\) must return shape \(2,\)"),
        (_ListMasses(count=2), TypeError, r"masses\(\) must return one array"),
        (_Laws(count=2), TypeError, "tuple of n = 2 of them, got a tuple of 1"),
        (_Laws(count=2, laws=(_Linear(),) * 3), TypeError, "got a tuple of 3"),
        (_Laws(count=2, laws=(_Linear(), 1.0)), TypeError, "holding 1.0"),
    ]
    for system, error, match in cases:
        with pytest.raises(error, match=match):
            ss.classify_grid(system, v0=v0)
        with pytest.raises(error, match=match):
            ss.simulate(system, t_end=1.0)
        with pytest.raises(error, match=match):
            ss.sensitivity_map(v0, system=system)
    ok = _Laws(count=2, laws=(_Linear(), _Linear(mu=0.5)))  # a tuple of n is fine
    assert ss.simulate(ok, t_end=1.0).sizes["oscillator"] == 2
    with pytest.raises(TypeError, match=r"did not set the parameter field\(s\) \['k3'\]"):
        _Stiff()


def test_frictionless_system_matches_modal_solution():
    # T01 = T02 = 0: a linear undamped system, solved exactly by the matrix exponential.
    m1, m2, k1, k2 = 4.0, 3.0, 11.77, 7.85
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    a[1, 0], a[1, 2] = -(k1 + k2) / m1, k2 / m1
    a[3, 0], a[3, 2] = k2 / m2, -k2 / m2
    y0 = np.array([0.01, 0.5, 0.01, 0.5])
    traj = ss.simulate(v0=1.0, T01=0.0, T02=0.0, t_end=30.0, dt_save=0.5)
    exact = np.stack([scipy.linalg.expm(a * t) @ y0 for t in traj.time.values])
    np.testing.assert_allclose(traj.position.values.T, exact[:, 0::2], atol=2e-7)
    np.testing.assert_allclose(traj.velocity.values.T, exact[:, 1::2], atol=2e-7)
    assert (traj.stuck == 0).all()


def test_frictionless_amplitudes_match_modal_solution():
    m1, m2, k1, k2 = 4.0, 3.0, 11.77, 7.85
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    a[1, 0], a[1, 2] = -(k1 + k2) / m1, k2 / m1
    a[3, 0], a[3, 2] = k2 / m2, -k2 / m2
    y0 = np.array([0.01, 0.5, 0.01, 0.5])
    ts = np.linspace(60.0, 120.0, 600_001)
    # exp(A t) y0 on a fine grid via the eigen-decomposition.
    lam, vec = np.linalg.eig(a)
    coef = np.linalg.solve(vec, y0)
    ys = np.real((vec[None, :, :] * (coef * np.exp(np.outer(ts, lam)))[:, None, :]).sum(-1))
    amp = 0.5 * (ys[:, 0::2].max(0) - ys[:, 0::2].min(0))
    ds = ss.classify_grid(v0=1.0, T01=0.0, T02=np.array([0.0]))
    np.testing.assert_allclose(ds.amplitude.values.ravel(), amp, rtol=1e-6)
    assert (ds.stick_count == 0).all()
    assert (ds.stick_class == 0).all()
    # A linear system is regular: the twin stays within 0.5% (+ tolerance) of A_i.
    assert (ds.divergence < 0.01).all()
    assert (ds.chaotic == 0).all()


@pytest.mark.parametrize("seed", range(5))
def test_hermite_extrema_of_a_cubic(seed):
    rng = np.random.default_rng(seed)
    c = rng.normal(size=4)
    h = rng.uniform(0.1, 2.0)

    def p(t):
        return c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3

    def dp(t):
        return c[1] + 2 * c[2] * t + 3 * c[3] * t**2

    lo, hi = hermite_extrema(
        jnp.asarray(p(0.0)), jnp.asarray(p(h)), jnp.asarray(dp(0.0)), jnp.asarray(dp(h)), h
    )
    dense = p(np.linspace(0, h, 200_001))
    np.testing.assert_allclose(float(lo), dense.min(), atol=1e-9)
    np.testing.assert_allclose(float(hi), dense.max(), atol=1e-9)


def test_stuck_masses_move_with_the_belt():
    traj = ss.simulate(v0=1.0, T01=30.0, T02=19.62, t_end=40.0, dt_save=0.01)
    x = traj.position.values
    v = traj.velocity.values
    force = np.stack([-(11.77 + 7.85) * x[0] + 7.85 * x[1], 7.85 * (x[0] - x[1])])
    T0 = np.broadcast_to(np.array([30.0, 19.62])[:, None], force.shape)
    stuck = traj.stuck.values == 1
    assert stuck[0].any() and stuck[1].any()
    # Stuck samples: at belt speed (the projection), force held. Exactly so, except for
    # samples inside the step of a break-away, where the dense interpolant sees the kink
    # of the acceleration: there within the stick band (1e-5 m/s).
    np.testing.assert_allclose(v[stuck], 1.0, atol=1e-5)
    assert np.mean(np.abs(v[stuck] - 1.0) < 1e-12) > 0.99
    assert (np.abs(force[stuck]) <= T0[stuck]).all()
    # Samples at belt speed with a force clearly inside the friction cone are stuck.
    clearly = (np.abs(v - 1.0) < 1e-12) & (np.abs(force) < T0 - 0.5)
    assert clearly.any()
    assert stuck[clearly].all()
