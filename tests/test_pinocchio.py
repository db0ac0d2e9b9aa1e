"""Pinocchio (``pin``, a rigid-body library no one here wrote) as the oracle of the plant's terms.

The arm of docs/MODEL.md §1 as a Pinocchio model: revolute joints about z, link i a body of mass m_i
(dry + added) with its centre of mass at l_i/2 along the link and inertia I_c,i about z; gravity along
−y. Then M = CRBA, C·φ̇ = RNEA(φ, φ̇, 0) with gravity off, G = the generalised gravity of a second model
whose link masses are the weights w_i (gravity acts on w, inertia on m: the paper's decision), and the
centre Jacobians are the linear x–y rows of each centre frame's Jacobian in the world frame.
Compared with the closed form (2 links, :mod:`jaxuw.model.plant`) and :mod:`jaxuw.model.nlink` (2, 3, 4 links).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest

from jaxuw.config.params import Plant
from jaxuw.model import nlink
from jaxuw.model import plant as P
from jaxuw.model.links import mass_properties
from jaxuw.sim.simulate import as_arrays

ARMS = {
    2: Plant(),
    3: Plant(m_dry=(2.0, 1.2, 0.6), length=(0.35, 0.3, 0.25), radius=(0.1, 0.08, 0.06)),
    4: Plant(
        m_dry=(2.0, 1.4, 0.9, 0.5),
        length=(0.35, 0.3, 0.28, 0.2),
        radius=(0.1, 0.09, 0.07, 0.05),
        ca=0.7,
        inertia_factor=1.0 / 12.0,
        net_weight=0.05,
    ),
}


def pinocchio_models(plant: Plant):
    """(inertial model, gravity model, centre-frame ids): same kinematics, masses m resp. w."""
    mp = mass_properties(as_arrays(plant, jnp.float64))
    m, w, l, inertia = (np.asarray(a) for a in (mp.m, mp.weight, mp.l, mp.inertia))
    models = []
    for masses in (m, w):
        model = pin.Model()
        model.gravity.linear = np.array([0.0, -plant.g, 0.0])
        parent, frames = 0, []
        for i, mass in enumerate(masses):
            at = pin.SE3(np.eye(3), np.array([l[i - 1] if i else 0.0, 0.0, 0.0]))
            jid = model.addJoint(parent, pin.JointModelRZ(), at, f"joint{i + 1}")
            # I_c about z as in eq. 30; the x and y moments do not enter planar motion
            body = pin.Inertia(
                mass, np.array([l[i] / 2, 0.0, 0.0]), np.diag([1e-3, 1e-3, inertia[i] * mass / m[i]])
            )
            model.appendBodyToJoint(jid, body, pin.SE3.Identity())
            frames.append(
                model.addFrame(
                    pin.Frame(
                        f"centre{i + 1}",
                        jid,
                        pin.SE3(np.eye(3), np.array([l[i] / 2, 0, 0])),
                        pin.FrameType.OP_FRAME,
                    )
                )
            )
            parent = jid
        models.append((model, frames))
    return models


def pinocchio_terms(plant: Plant, q, v):
    (model, frames), (gmodel, _) = pinocchio_models(plant)
    data, gdata = model.createData(), gmodel.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    g_saved = model.gravity.linear.copy()
    model.gravity.linear = np.zeros(3)
    cv = pin.rnea(model, data, q, v, np.zeros_like(q))
    model.gravity.linear = g_saved
    G = pin.computeGeneralizedGravity(gmodel, gmodel.createData(), q)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = np.stack(
        [pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:2] for f in frames]
    )
    del gdata
    return M, cv, G, J


@pytest.mark.parametrize("n", [2, 3, 4])
def test_plant_terms_equal_pinocchio(rng, n):
    """M, C·φ̇, G and the centre Jacobians of jaxuw.model.nlink and of jaxuw.model.plant's public functions agree with
    Pinocchio to 1e-12 at 20 random states."""
    plant = ARMS[n]
    pa = as_arrays(plant, jnp.float64)
    generic = jax.jit(
        lambda q, v: (
            nlink.inertia_matrix(pa, q),
            nlink.coriolis_matrix(pa, q, v) @ v,
            nlink.gravity_vector(pa, q),
            nlink.centre_jacobians(pa, q),
        )
    )
    closed = jax.jit(
        lambda q, v: (
            P.inertia_matrix(pa, q),
            P.coriolis_matrix(pa, q, v) @ v,
            P.gravity_vector(pa, q),
            P.link_jacobians(pa, q),
        )
    )
    for _ in range(20):
        q, v = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n)
        ref = pinocchio_terms(plant, q, v)
        # jaxuw.model.plant's public functions: the closed form at 2 links, jaxuw.model.nlink's beyond (not a 2-link answer)
        for ours in (generic(jnp.asarray(q), jnp.asarray(v)), closed(jnp.asarray(q), jnp.asarray(v))):
            for name, a, b in zip(("M", "C·φ̇", "G", "J"), ours, ref):
                scale = max(1.0, np.abs(b).max())
                np.testing.assert_allclose(
                    np.asarray(a), b, rtol=0, atol=1e-12 * scale, err_msg=f"{n} links: {name}"
                )


def test_calibration_options_change_what_pinocchio_says():
    """The oracle is not blind to the options: ¼ vs 1/12 inertia and dry vs net weight change M and G."""
    q, v = np.array([0.3, -0.7]), np.array([0.5, 1.0])
    M0, _, G0, _ = pinocchio_terms(Plant(), q, v)
    M1, _, _, _ = pinocchio_terms(Plant(inertia_factor=1.0 / 12.0), q, v)
    _, _, G1, _ = pinocchio_terms(Plant(net_weight=0.05), q, v)
    assert np.abs(M1 - M0).max() > 0.1 and np.abs(G1 - G0).max() > 0.1
