"""The set critic: permutation equivariance, padding, gradients; training on the committed dense
labels; the known answer (a box resting on the target, a free box) on fresh scenes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from policies.label_train import TrainConfig, batch_loss, targets, train
from policies.planner import plan, plan_exposure
from policies.set_critic import SetCritic
from policies.weights import CriticMeta, load_critic, save_critic
from twin.errors import UsageError
from twin.rl.label_store import read_labels

SMALL = Path(__file__).parent / "data" / "labels_small"
N_MAX, F = 40, 6


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Small networks train faster on one thread than on contended ones (2 shared cores)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _state(rng: np.random.Generator, n: int) -> torch.Tensor:
    s = np.zeros((N_MAX, F + 1))
    s[:n, :F] = rng.uniform(0, 1, (n, F))
    s[:n, -1] = 1.0
    return torch.as_tensor(s)


@pytest.fixture
def critic() -> SetCritic:
    torch.manual_seed(0)
    return SetCritic(N_MAX, F, d_model=16, heads=2, layers=2, ff=32).double().eval()


def test_q_and_gradients_permute_with_the_objects(critic: SetCritic) -> None:
    rng = np.random.default_rng(0)
    s = _state(rng, 12)
    perm = torch.as_tensor(np.concatenate([rng.permutation(12), np.arange(12, N_MAX)]))
    inv = torch.argsort(perm)
    q, qp = critic.q_all(s), critic.q_all(s[perm])
    torch.testing.assert_close(qp, q[perm])
    rows, alphas = torch.arange(12), torch.tensor([0.2, 0.7], dtype=torch.float64)
    g = critic.row_gradients(s, 3, rows, alphas)
    gp = critic.row_gradients(s[perm], int(inv[3]), inv[:12], alphas)  # the same objects, new slots
    torch.testing.assert_close(gp, g)
    e, ep = critic.exposure_all(s, 3), critic.exposure_all(s[perm], int(inv[3]))
    torch.testing.assert_close(ep, e[perm])


def test_padded_rows_change_nothing(critic: SetCritic) -> None:
    s = _state(np.random.default_rng(1), 9)
    s2 = s.clone()
    s2[20, :F] = 0.77  # garbage in an empty slot (mask 0)
    torch.testing.assert_close(critic.q_all(s2)[:9], critic.q_all(s)[:9], rtol=0, atol=1e-9)
    assert torch.isneginf(critic.q_all(s)[9:]).all()


def test_row_gradients_match_finite_differences(critic: SetCritic) -> None:
    s = _state(np.random.default_rng(2), 7)
    rows, alphas = torch.tensor([0, 2, 5]), torch.tensor([0.6, 0.9], dtype=torch.float64)
    g = critic.row_gradients(s, 2, rows, alphas)
    eps = 1e-6
    for a, r in enumerate(rows.tolist()):
        for b, alpha in enumerate(alphas.tolist()):
            x = s.clone()
            x[r] *= alpha

            def q(d: float, x: torch.Tensor = x, r: int = r) -> float:
                y = x.clone()
                y[r] += d * s[r]
                with torch.no_grad():
                    return float(critic.q_head(critic.encode(y[None])[0, 2]))

            fd = (q(eps) - q(-eps)) / (2 * eps)
            assert abs(fd - float(g[a, b])) < 1e-6 * max(1.0, abs(fd))


def test_bad_shapes_and_settings_are_refused(critic: SetCritic) -> None:
    with pytest.raises(UsageError, match="shape"):
        critic.q_all(torch.zeros(5, F + 1))
    with pytest.raises(UsageError, match="divisible"):
        SetCritic(N_MAX, F, d_model=10, heads=3)
    with pytest.raises(UsageError, match="architecture"):
        TrainConfig(arch="gnn")


def test_weights_round_trip_and_non_finite_weights_are_refused(critic: SetCritic, tmp_path: Path) -> None:
    meta = CriticMeta(N_MAX, F, arch="set", arch_config=critic.config())
    path = save_critic(tmp_path / "set.pt", critic.float(), meta)
    back, m = load_critic(path)
    assert m.arch == "set" and isinstance(back, SetCritic)
    s = _state(np.random.default_rng(3), 5).float()
    torch.testing.assert_close(back.q_all(s), critic.q_all(s))
    blob = torch.load(path, weights_only=True)
    blob["state_dict"]["q_head.2.bias"][:] = float("nan")
    torch.save(blob, tmp_path / "nan.pt")
    with pytest.raises(UsageError, match="NaN or infinite"):
        load_critic(tmp_path / "nan.pt")


@pytest.fixture(scope="module")
def labels():
    return read_labels([SMALL], "extended")


@pytest.mark.parametrize("arch", ["set", "mlp"])
def test_training_on_the_committed_labels_lowers_held_out_loss(labels, arch: str) -> None:
    cfg = TrainConfig(arch=arch, epochs=25, batch=16, seed=0, val_share=0.25,
                      set_config={"d_model": 32, "heads": 4, "layers": 2, "ff": 64})
    model, curve, facts = train(labels, cfg)
    assert facts["val_states"] > 0 and facts["train_states"] > facts["val_states"]
    assert curve[facts["best_epoch"] - 1]["val_loss"] < 0.5 * curve[0]["val_loss"], curve[0]
    # same seed, same critic
    again, _, _ = train(labels, cfg)
    s = torch.as_tensor(labels.obs[:3])
    torch.testing.assert_close(again.q_all(s), model.q_all(s))


def test_the_loss_rewards_the_right_order(labels) -> None:
    """A critic whose Q equals the targets has a lower loss than one whose Q is reversed."""
    q_t, q_m = targets(labels, 1.0)
    cfg = TrainConfig()

    class Fixed(torch.nn.Module):
        def __init__(self, q: np.ndarray) -> None:
            super().__init__()
            self.q = torch.as_tensor(q)

        def q_all(self, obs: torch.Tensor) -> torch.Tensor:
            return self.q

    args = (torch.as_tensor(labels.obs), torch.as_tensor(q_t), torch.as_tensor(q_m), torch.as_tensor(labels.progress),
            torch.as_tensor(labels.labelled), torch.as_tensor(labels.target_slot))
    good, _ = batch_loss(Fixed(q_t), cfg, *args)
    bad, _ = batch_loss(Fixed(-q_t), cfg, *args)
    assert float(good) < 1e-6 < float(bad)


def test_the_trained_set_critic_knows_the_box_on_the_target() -> None:
    """On the paper's features: a critic that must read the cover from the other objects' rows
    (the extended set puts it in the target's own row, where the influence cannot see it)."""
    from twin.rl.env import RemovalEnv

    cfg = TrainConfig(arch="set", epochs=30, batch=16, seed=0, val_share=0.2,
                      set_config={"d_model": 32, "heads": 4, "layers": 2, "ff": 64})
    model, _, _ = train(read_labels([SMALL], "paper"), cfg)
    env = RemovalEnv(mode="delete", features="paper")
    for seed in (900, 901, 902):  # scenes the labels never saw
        env.reset(seed=0, options={"scenario": "covered", "scenario_seed": seed})
        obs = env.last
        assert obs is not None and obs.target_slot is not None
        t, on, free = obs.target_slot, obs.names.index("box_01"), obs.names.index("box_02")
        pos = np.array([b.pos if b is not None else np.zeros(3) for b in obs.boxes])
        d = plan(model, obs.obs, t, pos)
        assert d.q[t] < d.q[on] - 0.5 and d.q[t] < d.q[free] - 0.5  # the covered target cannot be taken
        assert abs(d.influence[on]) > 2 * abs(d.influence[free])  # the paper's influence points at it
        feasible = obs.valid.copy()
        feasible[t] = False  # covered: the skill cannot grasp it (a feasible target would be taken at once)
        e = plan_exposure(model, obs.obs, t, pos, feasible)
        assert e.influence[on] > e.influence[free] + 0.5 and e.choice == on


def test_cli_trains_on_labels_and_judges_on_labels(tmp_path: Path, capsys) -> None:
    import json

    from twin.cli import main

    out = tmp_path / "c.pt"
    assert main(["train", "--from-labels", str(SMALL), "--arch", "set", "--features", "extended", "--epochs", "3",
                 "--d-model", "16", "--heads", "2", "--layers", "1", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert res["arch"] == "set" and meta["arch"] == "set" and meta["arch_config"]["goal_dim"] == 9
    assert len(meta["extra"]["labels_sha256"]) == 64 and meta["extra"]["label_states"] == res["states"]
    assert out.with_suffix(".curve.csv").read_text().count("\n") == 4  # header + 3 epochs
    assert main(["critic-eval", "--labels", str(SMALL), "--weights", str(out), "--json"]) == 0
    judged = json.loads(capsys.readouterr().out)
    hits = judged["target_term"]["all"]
    assert judged["states"] == res["states"] and hits["states"] >= 5 and hits["geometric"] == 1.0
    assert set(hits) >= {"paper", "influence", "exposure", "geometric", "chance"}


def test_exposure_policy_digs_from_the_top_when_the_target_is_hidden() -> None:
    """Perception without the target in view: the exposure variant takes the highest removable
    object, and its decision (Q, the height term, S) is kept for the decision view."""
    from policies.baselines import ExposurePolicy, SlotBoxes
    from twin.geometry.box import Box

    torch.manual_seed(0)
    critic = SetCritic(n_max=8, n_features=3, d_model=16, layers=1, heads=2).eval()
    boxes = [Box(f"b{k}", np.array([0.4 + 0.1 * k, 0.0, z]), np.array([0.08, 0.08, 0.08]), np.array([1.0, 0, 0, 0]))
             for k, z in enumerate((0.04, 0.20, 0.12))]
    obs = np.zeros((critic.n_max, 4), np.float32)
    obs[:3, :3] = 0.5
    obs[:3, -1] = 1.0
    policy = ExposurePolicy(critic, weight=100.0)  # the height term decides
    feasible = np.zeros(critic.n_max, bool)
    feasible[:3] = True
    choice = policy.hidden_target(obs, SlotBoxes.from_boxes(boxes, critic.n_max), feasible, np.random.default_rng(0))
    assert choice == 1  # the highest
    assert policy.last is not None and policy.last.choice == 1
    assert np.isfinite(policy.last.q[:3]).all() and np.isnan(policy.last.q[3:]).all()
    feasible[1] = False
    assert policy.hidden_target(obs, SlotBoxes.from_boxes(boxes, critic.n_max), feasible,
                                np.random.default_rng(0)) == 2
