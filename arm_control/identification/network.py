"""The network of eq. (9) on n joints: f_hat, g_hat and phi_hat of the arm, in torch and numpy.

One hidden layer of H tanh units h(x) on the whole normalised state x = (q, qd) (2 n inputs:
the n joint angles, then the n joint velocities) is shared by linear heads, and each
joint's saturation is a hard clip at its own learned level:

    f_hat_i(x) = [h, 1] . alpha_i,
    G_hat_ij(x) = [h, 1] . beta_ij,     g_hat_i(x) = max(G_hat_ii(x), g_min),
    u_hat_j = clip(v_j, -a_j, a_j) = v_j + phi_hat_j,   a_j = exp(rho_j) v_scale_j,

so that qdd_hat_i = f_hat_i + sum_j G_hat_ij u_hat_j (eq. 9 with the input matrix; for one
joint qdd_hat = f_hat + g_hat (v + phi_hat)). G_hat is the network's estimate of the input
matrix M(q)^-1 (rad/s^2 at joint i per N m at joint j), and g_hat, what `fg` gives the
laws, is its diagonal: the paper's law applied per joint (decentralised) divides by its
own joint's gain only, and leaves a torque at another joint to the fuzzy term. The
off-diagonal terms are identified with the diagonal all the same: without them each
joint's model would carry the other joints' torques as an error (on the two-link arm half
the elbow's acceleration), and the coupled variant uses them (`input_matrix`). g_hat is
positive and bounded away from zero by construction (the off-diagonal terms are not
bounded), and the network is never told umax: the levels a_j are learned. Everything is
computed in normalised units (`Normalisation`, per joint, stored with the weights); the
physical functions follow from it. For n = 1 this is the single-hinge network of the
paper, G_hat = g_hat.

A network is one flat float64 vector, laid out as `Architecture` says:

    [W1 (H x 2 n, row-major), b1 (H), rho (n) | alpha (n (H + 1)), beta (n n (H + 1))]

with joint i's f head at alpha[i (H + 1) : (i + 1) (H + 1)] (its H unit weights, then its
constant), and the head of G_ij at beta[(i n + j) (H + 1) : (i n + j + 1) (H + 1)]. For
n = 1 it is [W1 (H x 2), b1 (H), rho (1) | alpha (H + 1), beta (H + 1)], the layout of
every weights file before n joints. The part before the bar
is what the hybrid identification evolves; the heads after it are linear in the model and
are solved by least squares, joint by joint. Every torch function here takes a population
of such vectors, (P, D), and evaluates all of them in one batched call, and its samples as
(N, n) arrays (or (N,) for one joint, which then gives (P, N) results). torch is imported
inside them, not here: the control loop runs `NumpyEstimator` on floats, and a run that
only loads weights never pays torch's 2.5 s import.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from arm_control import checks
from arm_control.control.ops import ARRAY, Ops, Weights
from arm_control.identification import excitation
from arm_control.plant import params as plant_params

if TYPE_CHECKING:
    import torch

    from arm_control.scenario.spec import Scenario

#: The floor of g_hat, rad/s^2 per N m. The physical arm has g = 1/I = 2.34.
DEFAULT_G_MIN = 0.05
#: The most joints a network takes (issue 18: 1 <= n <= 7).
MAX_JOINTS = 7


@dataclass(frozen=True)
class Architecture:
    """The network's shape: H tanh units shared by the f and g heads of n joints, and
    g_hat's floor (one for every joint)."""

    hidden: int = 4  # H, tanh units of the shared hidden layer
    g_min: float = DEFAULT_G_MIN  # rad/s^2 per N m, g_hat >= g_min everywhere
    joints: int = 1  # n, the arm's actuated hinges: 2 n inputs, n outputs of each kind

    def __post_init__(self) -> None:
        checks.integer(self.hidden, "Architecture.hidden", minimum=1)
        checks.integer(self.joints, "Architecture.joints", minimum=1, maximum=MAX_JOINTS)
        checks.number(self.g_min, "Architecture.g_min", above=0)

    @property
    def inputs(self) -> int:
        """2 n: the joint angles, then the joint velocities."""
        return 2 * self.joints

    @property
    def n_nonlinear(self) -> int:
        """Entries the hybrid mode evolves: W1, b1 and rho, H (2 n + 1) + n (3 H + 1 for n = 1)."""
        return self.hidden * (self.inputs + 1) + self.joints

    @property
    def n_linear(self) -> int:
        """Entries of the linear heads alpha and beta, n (n + 1) (H + 1)."""
        return self.joints * (self.joints + 1) * (self.hidden + 1)

    @property
    def size(self) -> int:
        """D, the length of the flat parameter vector (5 H + 3 for n = 1)."""
        return self.n_nonlinear + self.n_linear

    def shapes(self) -> dict[str, tuple[int, ...]]:
        """The named blocks of the flat vector with their shapes, in layout order."""
        h, n = self.hidden, self.joints
        return {
            "W1": (h, self.inputs),
            "b1": (h,),
            "rho": (n,),
            "alpha": (n * (h + 1),),
            "beta": (n * n * (h + 1),),
        }

    def split(self, params: npt.ArrayLike) -> dict[str, np.ndarray]:
        """The flat vector (D,) as its named blocks (views)."""
        p = np.asarray(params, dtype=np.float64)
        if p.shape != (self.size,):
            raise ValueError(f"params must have shape ({self.size},), got {p.shape}")
        out, i = {}, 0
        for name, shape in self.shapes().items():
            n = int(np.prod(shape))
            out[name] = p[i : i + n].reshape(shape)
            i += n
        return out

    def heads(self, blocks: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The heads of `split`'s blocks: alpha as (n, H + 1) (row i: joint i's f head) and
        beta as (n, n, H + 1) ([i, j]: the head of G_ij)."""
        n, k = self.joints, self.hidden + 1
        return np.asarray(blocks["alpha"]).reshape(n, k), np.asarray(blocks["beta"]).reshape(
            n, n, k
        )

    def join(self, blocks: Mapping[str, npt.ArrayLike]) -> np.ndarray:
        """The flat vector (D,) from named blocks of the shapes `shapes()` gives."""
        parts = []
        for name, shape in self.shapes().items():
            b = np.asarray(blocks[name], dtype=np.float64)
            if b.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {b.shape}")
            parts.append(b.ravel())
        return np.concatenate(parts)


#: A per-joint number of `Normalisation`: a float for one joint, a tuple of n for n.
PerJoint = float | tuple[float, ...]


def _per_joint(value: Any) -> PerJoint:
    """A float for one joint, a tuple of floats for n: one written form for each n."""
    a = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"a per-joint number must be a number or a list of n, got {value!r}")
    return float(a[0]) if a.size == 1 else tuple(float(x) for x in a)


@dataclass(frozen=True)
class Normalisation:
    """Affine maps between physical and network units, per joint, from the training data.

    For joint i: q_n = (q - theta_mean) / theta_std, qd_n likewise with omega_mean and
    omega_std, v_n = v / v_scale (no offset, so that the clip stays symmetric), and the
    target qdd_n = (qdd - acc_mean) / acc_std. Each field is a float for one joint (the
    single-hinge names theta and omega are kept) or a tuple of n floats.
    """

    theta_mean: PerJoint  # rad
    theta_std: PerJoint  # rad
    omega_mean: PerJoint  # rad/s
    omega_std: PerJoint  # rad/s
    v_scale: PerJoint  # N m, RMS of the commands
    acc_mean: PerJoint  # rad/s^2
    acc_std: PerJoint  # rad/s^2

    def __post_init__(self) -> None:
        sizes = set()
        for f in fields(self):
            value = _per_joint(getattr(self, f.name))
            object.__setattr__(self, f.name, value)
            sizes.add(1 if isinstance(value, float) else len(value))
        if len(sizes) != 1:
            raise ValueError(
                f"Normalisation fields must all have one entry per joint, got sizes {sorted(sizes)}"
            )
        for name in ("theta_mean", "omega_mean", "acc_mean"):
            checks.numbers(getattr(self, name), f"Normalisation.{name}")
        for name in ("theta_std", "omega_std", "v_scale", "acc_std"):
            checks.numbers(getattr(self, name), f"Normalisation.{name}", above=0)

    @property
    def joints(self) -> int:
        """n, the joints it normalises."""
        v = self.theta_mean
        return 1 if isinstance(v, float) else len(v)

    def vector(self, name: str) -> np.ndarray:
        """The field `name` as an (n,) array."""
        return np.atleast_1d(np.asarray(getattr(self, name), dtype=np.float64))

    def to_dict(self) -> dict[str, float | list[float]]:
        """JSON-able: a float per field for one joint, a list of n for n."""
        return {
            f.name: v if isinstance(v := getattr(self, f.name), float) else list(v)
            for f in fields(self)
        }

    @classmethod
    def from_data(
        cls, theta: npt.ArrayLike, omega: npt.ArrayLike, v: npt.ArrayLike, acc: npt.ArrayLike
    ) -> Normalisation:
        """Means and standard deviations of training samples, each (N, n) (or (N,) for one
        joint), joint by joint.

        Raises:
            ValueError: a signal is constant or not finite.
        """
        th, om, vv, ac = (np.asarray(a, dtype=np.float64) for a in (theta, omega, v, acc))
        th, om, vv, ac = (a.reshape(len(a), -1) for a in (th, om, vv, ac))
        return cls(
            theta_mean=_per_joint(th.mean(axis=0)),
            theta_std=_per_joint(th.std(axis=0)),
            omega_mean=_per_joint(om.mean(axis=0)),
            omega_std=_per_joint(om.std(axis=0)),
            v_scale=_per_joint(np.sqrt(np.mean(vv**2, axis=0))),
            acc_mean=_per_joint(ac.mean(axis=0)),
            acc_std=_per_joint(ac.std(axis=0)),
        )

    def g_min_normalised(self, g_min: float) -> Any:
        """g_min in network units, per joint: g_hat = (acc_std / v_scale) g_n. A float for
        one joint, an (n,) array for n."""
        g = g_min * self.vector("v_scale") / self.vector("acc_std")
        return float(g[0]) if self.joints == 1 else g

    def inputs(self, q: npt.ArrayLike, qd: npt.ArrayLike) -> np.ndarray:
        """The network's normalised inputs x (N, 2 n) of states q, qd (N, n) (or (N,))."""
        n = self.joints
        qq = np.asarray(q, dtype=np.float64).reshape(-1, n)
        qqd = np.asarray(qd, dtype=np.float64).reshape(-1, n)
        x_q = (qq - self.vector("theta_mean")) / self.vector("theta_std")
        x_qd = (qqd - self.vector("omega_mean")) / self.vector("omega_std")
        return np.ascontiguousarray(np.concatenate([x_q, x_qd], axis=1))


# ---------------------------------------------------------------------------------------
# Batched torch evaluation: a population of P networks, (P, D), on N samples.


@dataclass(frozen=True)
class Blocks:
    """A population's parameters as tensors: W1 (P, H, 2 n), b1 (P, H), rho (P, n),
    alpha (P, n, H + 1), beta (P, n, n, H + 1)."""

    W1: torch.Tensor
    b1: torch.Tensor
    rho: torch.Tensor
    alpha: torch.Tensor
    beta: torch.Tensor


def unpack(params: torch.Tensor, arch: Architecture) -> Blocks:
    """Views of a population (P, D) as its blocks (P, ...)."""
    h, n, m = arch.hidden, arch.joints, arch.inputs
    p = params.reshape(-1, arch.size)
    i = 0
    W1 = p[:, i : i + m * h].reshape(-1, h, m)
    i += m * h
    b1 = p[:, i : i + h]
    i += h
    rho = p[:, i : i + n]
    i += n
    alpha = p[:, i : i + n * (h + 1)].reshape(-1, n, h + 1)
    i += n * (h + 1)
    beta = p[:, i : i + n * n * (h + 1)].reshape(-1, n, n, h + 1)
    return Blocks(W1, b1, rho, alpha, beta)


def hidden_layer(W1: torch.Tensor, b1: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """h = tanh(W1 x + b1) for P networks at N normalised states, feature-major.

    Args:
        W1: (P, H, 2 n).
        b1: (P, H).
        x: (N, 2 n), normalised (q, qd).

    Returns:
        (P, H, N). Feature-major, so that each unit's row is contiguous: slicing and
        stacking rows is cheap where concatenating along a last axis of size H is not.
    """
    import torch

    return torch.tanh(torch.baddbmm(b1[:, :, None], W1, x.T.expand(W1.shape[0], x.shape[1], -1)))


def clip_level(rho: torch.Tensor) -> torch.Tensor:
    """a_n = exp(rho), the clip level in units of v_scale, of the shape of rho."""
    import torch

    return torch.exp(rho)


def saturate(rho: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """u_n = clip(v_n, -a_n, a_n) = v_n + phi_hat_n, (P, N), for one joint's v_n (N,) and
    rho (P,)."""
    import torch

    a = clip_level(rho)[:, None]
    return torch.minimum(torch.maximum(v[None, :], -a), a)


def _head(w: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """[h, 1] . w for P networks: w (P, H + 1), h (P, H, N) -> (P, N)."""
    import torch

    return torch.bmm(w[:, None, :-1], h)[:, 0, :] + w[:, -1:]


def _columns(a: torch.Tensor, n: int, what: str) -> list[torch.Tensor]:
    """The n joints' columns (N,) of samples (N, n), or the one of (N,) for n = 1."""
    if a.ndim == 1 and n == 1:
        return [a]
    if a.ndim != 2 or a.shape[1] != n:
        raise ValueError(f"{what} must have shape (N, {n}), got {tuple(a.shape)}")
    return [a[:, i].contiguous() for i in range(n)]


def _per_joint_floor(g_min_n: Any, n: int) -> list[float]:
    """g_n's floor of each joint: one number for all, or (n,)."""
    g = np.broadcast_to(np.asarray(g_min_n, dtype=np.float64), (n,))
    return [float(x) for x in g]


def _stack(parts: list[torch.Tensor], like: torch.Tensor) -> torch.Tensor:
    """Per-joint results (P, N) as (P, N, n), or the one (P, N) where the samples were (N,)."""
    import torch

    return parts[0] if like.ndim == 1 else torch.stack(parts, dim=-1)


def _model(
    b: Blocks, x: torch.Tensor, vs: list[torch.Tensor], floors: list[float]
) -> tuple[list[torch.Tensor], list[list[torch.Tensor]], list[torch.Tensor]]:
    """f_n,i, G_n,ij (the diagonal floored) and u_n,j of P networks, each (P, N), by joint."""
    import torch

    h = hidden_layer(b.W1, b.b1, x)
    n = len(vs)
    u = [saturate(b.rho[:, j], vs[j]) for j in range(n)]
    f = [_head(b.alpha[:, i], h) for i in range(n)]
    G = [[_head(b.beta[:, i, j], h) for j in range(n)] for i in range(n)]
    for i in range(n):
        G[i][i] = torch.clamp(G[i][i], min=floors[i])
    return f, G, u


def _residual(
    y: torch.Tensor, f: torch.Tensor, G: list[torch.Tensor], u: list[torch.Tensor], i: int
) -> torch.Tensor:
    """e_m,i = y_i - f_i - G_ii u_i - sum_{j != i} G_ij u_j, (P, N): for one joint
    y - f - g u, in that order."""
    e = y[None, :] - f - G[i] * u[i]
    for j in range(len(u)):
        if j != i:
            e = e - G[j] * u[j]
    return e


def forward(
    params: torch.Tensor, x: torch.Tensor, v: torch.Tensor, arch: Architecture, g_min_n: Any
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """f_n, g_n (the diagonal of G_n) and u_n of P networks at N samples, in network units
    (eq. 9).

    Args:
        params: (P, D) flat parameter vectors.
        x: (N, 2 n) normalised states.
        v: (N, n) normalised commands v_n ((N,) for one joint).
        arch: the architecture.
        g_min_n: the floor of g_n (`Normalisation.g_min_normalised`), one or (n,).

    Returns:
        (f_n, g_n, u_n), each (P, N, n) ((P, N) for v of (N,)); for one joint
        qdd_n = f_n + g_n u_n (`input_matrix_n` gives the whole G_n).
    """
    b = unpack(params, arch)
    floors = _per_joint_floor(g_min_n, arch.joints)
    f, G, u = _model(b, x, _columns(v, arch.joints, "v"), floors)
    return _stack(f, v), _stack([G[i][i] for i in range(arch.joints)], v), _stack(u, v)


def input_matrix_n(
    params: torch.Tensor, x: torch.Tensor, arch: Architecture, g_min_n: Any
) -> torch.Tensor:
    """G_n of P networks at N states, (P, N, n, n), in network units: G_n,ij is joint i's
    normalised acceleration per unit of joint j's normalised command."""
    import torch

    b = unpack(params, arch)
    n = arch.joints
    zero = torch.zeros(x.shape[0], n, dtype=x.dtype)
    _, G, _ = _model(b, x, _columns(zero, n, "v"), _per_joint_floor(g_min_n, n))
    return torch.stack([torch.stack(row, dim=-1) for row in G], dim=-2)


def _mean_over_joints(parts: list[torch.Tensor]) -> torch.Tensor:
    """J = the mean of the joints' J_i: for one joint J_0 itself, bit for bit."""
    return sum(parts[1:], parts[0]) / len(parts) if len(parts) > 1 else parts[0]


def mean_square_error(
    params: torch.Tensor,
    x: torch.Tensor,
    v: torch.Tensor,
    y: torch.Tensor,
    arch: Architecture,
    g_min_n: Any,
) -> torch.Tensor:
    """J = mean over the joints of mean(e_m,i^2), e_m,i = qdd_n,i - qdd_hat_n,i  (eqs. 12
    and 14, read as a mean square, joint by joint).

    In network units, so each joint's term is its model error's mean square over the
    variance of its qdd, and every joint weighs the same.

    Returns:
        (P,), one J per network.
    """
    import torch

    n = arch.joints
    b = unpack(params, arch)
    f, G, u = _model(b, x, _columns(v, n, "v"), _per_joint_floor(g_min_n, n))
    ys = _columns(y, n, "y")
    return _mean_over_joints(
        [torch.mean(_residual(ys[i], f[i], G[i], u, i) ** 2, dim=1) for i in range(n)]
    )


def hybrid_fit(
    nonlinear: torch.Tensor,
    x: torch.Tensor,
    v: torch.Tensor,
    y: torch.Tensor,
    arch: Architecture,
    g_min_n: Any,
    ridge: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The heads alpha, beta that fit qdd_n best for each member's hidden layer and clips.

    The model is linear in them: qdd_n,i = [h, 1] . alpha_i + sum_j u_n,j [h, 1] .
    beta_ij, so every joint's equation has the same features Phi = [h, 1, u_n,1 h, u_n,1,
    ..., u_n,n h, u_n,n] (N, (n + 1) (H + 1)); for each of the P members the
    ridge-regularised normal equations (Phi^T Phi + ridge N I) theta_i = Phi^T y_i are
    solved for all n joints by one batched Cholesky factorisation. g's floor is not part
    of this linear fit; J is then evaluated with it, as `mean_square_error` does.

    Args:
        nonlinear: (P, H (2 n + 1) + n) hidden-layer weights, biases and rho, float64.
        x, v, y: (N, 2 n), (N, n), (N, n) normalised training data ((N,) for one joint).
        arch: the architecture.
        g_min_n: the floor of g_n, one or (n,).
        ridge: the regularisation, relative to N.

    Returns:
        (P, D) full parameter vectors and their J (P,). A member whose normal equations
        are singular gets NaN heads and J, which DE counts as the worst.
    """
    import torch

    P, N = nonlinear.shape[0], x.shape[0]
    h, n, m = arch.hidden, arch.joints, arch.inputs
    W1 = nonlinear[:, : m * h].reshape(P, h, m)
    b1 = nonlinear[:, m * h : (m + 1) * h]
    rho = nonlinear[:, (m + 1) * h :]
    k = h + 1
    floors = _per_joint_floor(g_min_n, n)
    vs, ys = _columns(v, n, "v"), _columns(y, n, "y")
    u = [saturate(rho[:, j], vs[j]) for j in range(n)]
    phi = torch.empty((P, (n + 1) * k, N), dtype=nonlinear.dtype)
    # The hidden layer is written straight into the feature block: hidden_layer, in place.
    torch.baddbmm(b1[:, :, None], W1, x.T.expand(P, m, N), out=phi[:, :h]).tanh_()
    phi[:, h] = 1.0
    for j in range(n):
        torch.mul(phi[:, :k], u[j][:, None, :], out=phi[:, (j + 1) * k : (j + 2) * k])
    gram = torch.bmm(phi, phi.transpose(1, 2))
    gram.diagonal(dim1=1, dim2=2).add_(ridge * N)
    target = ys[0][:, None] if n == 1 else torch.stack(ys, dim=1)  # (N, n)
    rhs = torch.bmm(phi, target.expand(P, N, n))
    chol, info = torch.linalg.cholesky_ex(gram)
    heads = torch.cholesky_solve(rhs, chol)  # (P, (n + 1) k, n)
    heads = torch.where((info == 0)[:, None, None], heads, torch.full_like(heads, math.nan))
    alphas, betas, Js = [], [], []
    for i in range(n):
        hi = heads[..., i]
        f = torch.bmm(hi[:, None, :k], phi[:, :k])[:, 0]
        G = [torch.bmm(hi[:, None, (j + 1) * k : (j + 2) * k], phi[:, :k])[:, 0] for j in range(n)]
        G[i] = torch.clamp(G[i], min=floors[i])
        Js.append(torch.mean(_residual(ys[i], f, G, u, i) ** 2, dim=1))
        alphas.append(hi[:, :k])
        betas.append(hi[:, k:])
    return torch.cat([nonlinear, *alphas, *betas], dim=1), _mean_over_joints(Js)


# ---------------------------------------------------------------------------------------
# One network in physical units.


def _levels(rho: np.ndarray, norm: Normalisation) -> np.ndarray:
    """a_i = exp(rho_i) v_scale_i, N m, (n,), with libm's exp (as `umax_hat` has it)."""
    a = np.array(
        [math.exp(r) * s for r, s in zip(rho, norm.vector("v_scale"), strict=True)],
        dtype=np.float64,
    )
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class Network:
    """One identified (or untrained) network with its normalisation."""

    arch: Architecture
    norm: Normalisation
    params: np.ndarray  # (D,) float64, the flat vector

    def __post_init__(self) -> None:
        p = np.array(self.params, dtype=np.float64)
        if p.shape != (self.arch.size,):
            raise ValueError(f"params must have shape ({self.arch.size},), got {p.shape}")
        if self.norm.joints != self.arch.joints:
            raise ValueError(
                f"the normalisation is for {self.norm.joints} joints, the architecture "
                f"for {self.arch.joints}"
            )
        p.flags.writeable = False
        object.__setattr__(self, "params", p)

    @classmethod
    def initial(cls, arch: Architecture, norm: Normalisation, seed: int) -> Network:
        """The untrained network: every layer uniform in +-1/sqrt(fan_in), as torch's
        nn.Linear initialises it, and the clips at one v_scale (rho = 0). Seeded.
        """
        rng = np.random.default_rng(seed)
        h, n = arch.hidden, arch.joints
        k1, k2 = 1.0 / math.sqrt(arch.inputs), 1.0 / math.sqrt(h)
        blocks = {
            "W1": rng.uniform(-k1, k1, (h, arch.inputs)),
            "b1": rng.uniform(-k1, k1, h),
            "rho": np.zeros(n),
            "alpha": rng.uniform(-k2, k2, n * (h + 1)),
            "beta": rng.uniform(-k2, k2, n * n * (h + 1)),
        }
        return cls(arch, norm, arch.join(blocks))

    @property
    def levels(self) -> np.ndarray:
        """a_i = exp(rho_i) v_scale_i, N m, (n,): the learned saturation level of each joint."""
        return _levels(self.arch.split(self.params)["rho"], self.norm)

    @property
    def umax_hat(self) -> float:
        """a = exp(rho) v_scale, N m: the learned saturation level of a single-hinge network
        (`levels` for n joints)."""
        if self.arch.joints != 1:
            raise ValueError(
                f"umax_hat is the level of a single-hinge network; this one has "
                f"{self.arch.joints} joints: use levels"
            )
        return float(
            math.exp(self.arch.split(self.params)["rho"][0]) * self.norm.vector("v_scale")[0]
        )

    def predict(
        self, theta: npt.ArrayLike, omega: npt.ArrayLike, v: npt.ArrayLike
    ) -> dict[str, np.ndarray]:
        """The reference (torch) evaluation in physical units.

        Args:
            theta: joint angles q, rad, (N, n) (or (N,) for one joint).
            omega: joint velocities qd, rad/s, likewise.
            v: commands, N m, likewise.

        Returns:
            f_hat (rad/s^2), g_hat (rad/s^2 per N m, the diagonal of the input matrix),
            phi_hat (N m) and acc_hat (rad/s^2, eq. 9 with the whole input matrix), each
            of the shape of v; and input_matrix, G_hat (N, n, n), rad/s^2 per N m.
        """
        import torch

        nm, n = self.norm, self.arch.joints
        vv = np.asarray(v, dtype=np.float64)
        # A command for every state, as the states are given (one v for all: broadcast).
        vv = np.broadcast_to(vv, np.broadcast_shapes(vv.shape, np.shape(theta)))
        shape = vv.shape if vv.ndim else (1,)
        vv = vv.reshape(-1, n)
        x = torch.from_numpy(nm.inputs(theta, omega))
        p = torch.from_numpy(self.params.copy())[None, :]
        g_min_n = nm.g_min_normalised(self.arch.g_min)
        with torch.no_grad():
            vn = torch.from_numpy(vv / nm.vector("v_scale"))
            f, g, u = forward(p, x, vn, self.arch, g_min_n)
            G = input_matrix_n(p, x, self.arch, g_min_n)[0].numpy()
        acc_std, v_scale = nm.vector("acc_std"), nm.vector("v_scale")
        f_hat = nm.vector("acc_mean") + acc_std * f[0].numpy()
        g_hat = acc_std / v_scale * g[0].numpy()
        u_hat = v_scale * u[0].numpy()
        G_hat = acc_std[:, None] / v_scale[None, :] * G
        acc_hat = f_hat + g_hat * u_hat
        for i in range(n):
            for j in range(n):
                if j != i:
                    acc_hat[:, i] = acc_hat[:, i] + G_hat[:, i, j] * u_hat[:, j]
        out = {"f_hat": f_hat, "g_hat": g_hat, "phi_hat": u_hat - vv, "acc_hat": acc_hat}
        return {k: a.reshape(shape) for k, a in out.items()} | {"input_matrix": G_hat}

    def estimator(self) -> NumpyEstimator:
        """The fast numpy / pure-Python path for the control loop."""
        return NumpyEstimator(self)


class NumpyEstimator:
    """The network as an `estimators.Estimator`, for the control loop, on n joints.

    The normalisation is folded into the weights once, so that hidden unit j is
    z_j = tanh(sum_k P_jk q_k + sum_k Q_jk qd_k + r_j) and joint i's heads are
    f_hat_i = cf_i + sum_j S_ij z_j and g_hat_i = max(cg_i + sum_j T_ij z_j, g_min):
    g_hat is the diagonal of the input matrix M^-1 (the decentralised law's gain).

    Two forms, written over the number flavour `o`:
    - q, qd of shape (B, n) on an array flavour (the contract of control/estimators.py):
      f_hat, g_hat and phi_hat (B, n); the H units as one (H, B) array, summed input by
      input and unit by unit, in order (an arm's bits do not depend on its batch), with the
      flavour's tanh: on `ops.ARRAY` libm's, whose bits one arm's generated step keeps.
    - one joint on casadi symbols (`ops.symbolic()`, the MPC's problem) or on (B,) arrays:
      a loop over the H units with the flavour's layer operations (`ops.tanh_layer`,
      `ops.weighted_sum`), as before n joints.

    Attributes:
        joints: n.
        units: one joint: per hidden unit (p, q, r, s, t): the unit is tanh(p theta + q
            omega + r), weighted s in f_hat and t in g_hat.
        p, q, r, s, t: the same numbers, each an `ops.Weights` over the units.
        cf, cg: one joint: the heads' constants, rad/s^2 and rad/s^2 per N m.
        g_min: g_hat's floor, rad/s^2 per N m.
        levels: the learned saturation levels a_i, N m, (n,): phi_hat_i = clip(v_i, -a_i,
            a_i) - v_i; `a` is the one level of a single-hinge network.
    """

    def __init__(self, network: Network):
        nm, arch = network.norm, network.arch
        n, h = arch.joints, arch.hidden
        b = arch.split(network.params)
        W1, b1 = b["W1"], b["b1"]
        self.network = network
        self.joints = n
        self.g_min = float(arch.g_min)
        a_q = W1[:, :n] / nm.vector("theta_std")  # (H, n)
        a_qd = W1[:, n:] / nm.vector("omega_std")
        c = b1
        for k in range(n):
            c = c - a_q[:, k] * nm.vector("theta_mean")[k]
        for k in range(n):
            c = c - a_qd[:, k] * nm.vector("omega_mean")[k]
        acc_std, acc_mean = nm.vector("acc_std"), nm.vector("acc_mean")
        gscale = acc_std / nm.vector("v_scale")
        alpha, beta = arch.heads(b)
        diagonal = beta[np.arange(n), np.arange(n)]  # (n, H + 1): the heads of G_ii
        mf = acc_std[:, None] * alpha[:, :-1]  # (n, H)
        mg = gscale[:, None] * diagonal[:, :-1]
        cf = acc_mean + acc_std * alpha[:, -1]  # (n,)
        cg = gscale * diagonal[:, -1]
        # The whole input matrix, G_ij in rad/s^2 at joint i per N m at joint j: (n, n, H).
        mscale = acc_std[:, None] / nm.vector("v_scale")[None, :]
        self._mG = tuple(np.ascontiguousarray(mscale * beta[:, :, j]) for j in range(h))
        self._cG = np.ascontiguousarray(mscale * beta[:, :, -1])
        self.levels = _levels(b["rho"], nm)
        # The (B, n) form: one (H, 1) column per input, (n,) rows of the heads per unit.
        self._in_cols = tuple(np.ascontiguousarray(w.reshape(h, 1)) for w in (*a_q.T, *a_qd.T))
        self._c_col = np.ascontiguousarray(c.reshape(h, 1))
        # f and g side by side, (2 n,): [f_hat_1..n, G_hat_11..nn's diagonal].
        self._c_fg = np.concatenate([cf, cg])
        self._m_fg = tuple(np.concatenate([mf[:, j], mg[:, j]]) for j in range(h))
        if n == 1:
            self.cf = float(cf[0])
            self.cg = float(cg[0])
            self.a = float(self.levels[0])
            self.units = tuple(
                (float(p), float(q), float(r), float(s), float(t))
                for p, q, r, s, t in zip(a_q[:, 0], a_qd[:, 0], c, mf[0], mg[0], strict=True)
            )
            self.p, self.q, self.r, self.s, self.t = (
                Weights(w) for w in zip(*self.units, strict=True)
            )

    def _joints_form(self, q: Any, o: Ops) -> bool:
        """Whether q is a (B, n) array (else one joint on floats or (B,) arrays)."""
        if not o.scalar and np.ndim(q) == 2:
            if np.shape(q)[1] != self.joints:
                raise ValueError(
                    f"states must have shape (B, {self.joints}) for this network, got {np.shape(q)}"
                )
            return True
        if self.joints != 1:
            raise ValueError(
                f"this network has {self.joints} joints: give states of shape (B, "
                f"{self.joints}) on an array flavour, got {np.shape(q)} on {o.name}"
            )
        return False

    def fg(self, theta: Any, omega: Any, o: Ops = ARRAY) -> tuple[Any, Any]:
        """f_hat (rad/s^2) and g_hat (rad/s^2 per N m, the diagonal of M^-1) at the states
        (eq. 9): (B, n) each for q, qd (B, n); floats or (B,) for one joint."""
        if self._joints_form(theta, o):
            return self._fg_joints(np.asarray(theta), np.asarray(omega), o)
        z = o.tanh_layer(self.p, self.q, self.r, theta, omega)
        f = o.weighted_sum(self.cf + 0.0 * theta, self.s, z)
        g = o.weighted_sum(self.cg + 0.0 * theta, self.t, z)
        return f, o.maximum(g, self.g_min)

    def _hidden(self, q: np.ndarray, qd: np.ndarray, o: Ops) -> np.ndarray:
        """The hidden units z (H, B) at states (B, n): the inputs added one by one, in order."""
        n = self.joints
        ins = [q[:, k] for k in range(n)] + [qd[:, k] for k in range(n)]
        pre = self._in_cols[0] * ins[0]
        for w, x in zip(self._in_cols[1:], ins[1:], strict=True):
            pre = pre + w * x
        return np.asarray(o.tanh(pre + self._c_col))

    def _fg_joints(self, q: np.ndarray, qd: np.ndarray, o: Ops) -> tuple[np.ndarray, np.ndarray]:
        z = self._hidden(q, qd, o)
        fg = self._c_fg + 0.0 * np.concatenate([q, q], axis=1)  # (B, 2 n)
        for j in range(len(self._m_fg)):
            fg = fg + self._m_fg[j] * z[j][:, None]
        n = self.joints
        return fg[:, :n], o.maximum(fg[:, n:], self.g_min)

    def input_matrix(self, q: Any, qd: Any, o: Ops = ARRAY) -> np.ndarray:
        """G_hat, the network's input matrix M^-1 (rad/s^2 at joint i per N m at joint j),
        (B, n, n) at states (B, n); its diagonal is `fg`'s g_hat, floored likewise."""
        symbols = getattr(o, "name", "") == "symbolic array"  # casadi entries (the MPC)
        q, qd = (np.asarray(x, dtype=object if symbols else np.float64) for x in (q, qd))
        if q.ndim != 2 or q.shape[1] != self.joints or o.scalar:
            raise ValueError(
                f"input_matrix takes states of shape (B, {self.joints}) on an array flavour, "
                f"got {q.shape} on {o.name}"
            )
        z = self._hidden(q, qd, o)
        G = self._cG + 0.0 * q[:, :, None]
        for j in range(len(self._mG)):
            G = G + self._mG[j] * z[j][:, None, None]
        d = np.arange(self.joints)
        G[:, d, d] = o.maximum(G[:, d, d], self.g_min)
        return G

    def phi(self, theta: Any, omega: Any, v: Any, o: Ops = ARRAY) -> Any:
        """phi_hat = clip(v, -a, a) - v, N m, per joint: the learned saturation (eq. 2 at
        each joint's level a_i); (B, n) for v (B, n)."""
        if self._joints_form(theta, o):
            return plant_params.saturate(v, self.levels, o.clip) - v
        return plant_params.saturate(v, self.a, o.clip) - v


def untrained_estimator(scenario: Scenario, seed: int = 0) -> NumpyEstimator:
    """The network at its untrained initialisation (the paper's "DE deactivated").

    The weights are `Network.initial(seed)`; the normalisation is that of the scenario's
    excitation data (seeded), so the untrained network sees inputs of the usual scale.
    """
    data = excitation.collect(scenario, excitation.ExcitationOptions(seed=seed))
    t = data.train
    norm = Normalisation.from_data(t.theta, t.omega, t.v, t.acc)
    return Network.initial(Architecture(joints=norm.joints), norm, seed).estimator()
