"""The removability critic: batched query, masking, purity, gradients, weights files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from policies.critic import Critic
from policies.weights import CriticMeta, load_critic, save_critic
from twin.errors import DataError, UsageError

N_MAX, F = 40, 9


def random_state(rng: np.random.Generator, n_obj: int, n_max: int = N_MAX, f: int = F) -> torch.Tensor:
    s = np.zeros((n_max, f + 1))
    slots = rng.permutation(n_max)[:n_obj]
    s[slots, :f] = rng.uniform(0, 1, (n_obj, f))
    s[slots, -1] = 1.0
    return torch.as_tensor(s)


@pytest.fixture
def critic() -> Critic:
    torch.manual_seed(0)
    return Critic(N_MAX, F, (32, 24), "elu").double()


def test_three_linear_layers_over_state_and_action(critic: Critic) -> None:
    linears = [m for m in critic.modules() if isinstance(m, torch.nn.Linear)]
    assert [lin.in_features for lin in linears] == [N_MAX * (F + 1) + N_MAX, 32, 24]
    assert linears[-1].out_features == 1


def test_q_all_equals_one_forward_per_onehot(critic: Critic) -> None:
    rng = np.random.default_rng(0)
    states = torch.stack([random_state(rng, n) for n in (1, 7, 30)])
    q = critic.q_all(states)
    assert q.shape == (3, N_MAX)
    for b in range(3):
        eye = torch.eye(N_MAX, dtype=torch.float64)
        ref = critic(states[b].expand(N_MAX, N_MAX, F + 1), eye).squeeze(-1)
        valid = states[b, :, -1] == 1
        torch.testing.assert_close(q[b][valid], ref[valid])
        assert torch.isneginf(q[b][~valid]).all()
        torch.testing.assert_close(critic.q_all(states[b]), q[b])  # single == batched row


def test_q_is_a_pure_function_of_the_state(critic: Critic) -> None:
    s = random_state(np.random.default_rng(1), 12)
    first = critic.q_all(s)
    critic.train()
    critic.q_all(random_state(np.random.default_rng(2), 5))  # no hidden state carried over
    torch.testing.assert_close(critic.q_all(s.clone()), first, rtol=0, atol=0)


def test_gradient_wrt_state_matches_finite_differences(critic: Critic) -> None:
    s = random_state(np.random.default_rng(3), 10).requires_grad_(True)
    slot = int(torch.nonzero(s[:, -1])[4])
    critic.q_all(s)[slot].backward()
    assert s.grad is not None and s.grad.abs().sum() > 0
    eps = 1e-6
    rng = np.random.default_rng(4)
    for row, col in zip(rng.integers(0, N_MAX, 12), rng.integers(0, F + 1, 12), strict=True):
        plus, minus = s.detach().clone(), s.detach().clone()
        plus[row, col] += eps
        minus[row, col] -= eps
        with torch.no_grad():
            fd = (critic(plus[None], torch.eye(N_MAX, dtype=torch.float64)[slot][None])
                  - critic(minus[None], torch.eye(N_MAX, dtype=torch.float64)[slot][None])) / (2 * eps)
        assert float(s.grad[row, col]) == pytest.approx(float(fd), rel=1e-5, abs=1e-8)


def test_row_gradients_equal_autograd_through_the_scaled_states(critic: Critic) -> None:
    s = random_state(np.random.default_rng(6), 8)
    rows = torch.nonzero(s[:, -1]).flatten()
    alphas = torch.tensor([0.1, 0.5, 0.93], dtype=torch.float64)
    target = int(rows[2])
    fast = critic.row_gradients(s, target, rows, alphas)
    for a, r in enumerate(rows.tolist()):
        for k, alpha in enumerate(alphas.tolist()):
            x = s.clone()
            x[r] *= alpha
            x.requires_grad_(True)
            critic(x[None], torch.eye(N_MAX, dtype=torch.float64)[target][None]).sum().backward()
            assert x.grad is not None
            assert float(fast[a, k]) == pytest.approx(float(x.grad[r] @ s[r]), rel=1e-9, abs=1e-12)
    critic.zero_grad(set_to_none=True)
    critic.row_gradients(s, target, rows, alphas)
    assert all(p.grad is None for p in critic.parameters())  # no side effect on training state


def test_bad_shapes_are_usage_errors(critic: Critic) -> None:
    with pytest.raises(UsageError, match="q_all needs a state of shape"):
        critic.q_all(torch.zeros(N_MAX, F))
    with pytest.raises(UsageError, match="action must have 40"):
        critic(torch.zeros(1, N_MAX, F + 1, dtype=torch.float64), torch.zeros(1, 3))
    with pytest.raises(UsageError, match="hidden"):
        Critic(N_MAX, F, (32,))


def _saved(tmp_path: Path, critic: Critic) -> Path:
    meta = CriticMeta(N_MAX, F, critic.hidden, "elu", tuple(f"f{j}" for j in range(F)),
                      "clutternav train --mode delete --steps 10", 7, "delete", 0.0, 10)
    return save_critic(tmp_path / "c.pt", critic, meta)


def test_weights_roundtrip_with_metadata(tmp_path: Path, critic: Critic) -> None:
    path = _saved(tmp_path, critic)
    assert path.with_suffix(".json").is_file()
    assert path.stat().st_size < 100_000
    loaded, meta = load_critic(path, n_max=N_MAX, n_features=F)
    assert meta.seed == 7 and meta.removal_mode == "delete" and meta.hidden == (32, 24)
    assert meta.command.startswith("clutternav train")
    s = random_state(np.random.default_rng(5), 9)
    torch.testing.assert_close(loaded.q_all(s.float()), critic.q_all(s).float(), atol=1e-5, rtol=1e-5)


def test_weights_errors_name_file_and_mismatch(tmp_path: Path, critic: Critic) -> None:
    path = _saved(tmp_path, critic)
    with pytest.raises(UsageError, match=r"missing\.pt: file not found"):
        load_critic(tmp_path / "missing.pt")
    with pytest.raises(UsageError, match=r"c\.pt: trained for n_max=40, observations have 30"):
        load_critic(path, n_max=30)
    with pytest.raises(UsageError, match=r"c\.pt: trained for 9 features per object, observations have 10"):
        load_critic(path, n_features=10)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(DataError, match=r"cut\.pt: unreadable or truncated"):
        load_critic(cut)
    other = tmp_path / "other.pt"
    torch.save({"weights": 1}, other)
    with pytest.raises(DataError, match="not a clutternav-critic/1 file"):
        load_critic(other)
    blob = torch.load(path, weights_only=True)
    blob["metadata"]["hidden"] = [16, 16]
    torch.save(blob, tmp_path / "bad.pt")
    with pytest.raises(UsageError, match="tensors do not match the metadata"):
        load_critic(tmp_path / "bad.pt")


def test_critic_eval_judges_several_critics_on_one_set_of_true_costs(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """Two critics of different feature sets in one run: the true costs are measured once and
    each critic's file equals what a run of that critic alone writes."""
    import json

    from twin.cli import main

    both = "policies/weights/critic_delete.pt,policies/weights/critic_delete_extended.pt"
    common = ["critic-eval", "--scenarios", "pyramid", "--seeds", "500", "--json"]
    assert main([*common, "--weights", both, "--out", str(tmp_path / "both")]) == 0
    for name in ("critic_delete", "critic_delete_extended"):
        assert main([*common, "--weights", f"policies/weights/{name}.pt", "--out", str(tmp_path / name)]) == 0
        alone = json.loads((tmp_path / name / f"{name}_delete.json").read_text())
        joint = json.loads((tmp_path / "both" / f"{name}_delete.json").read_text())
        assert joint["scenes"] == alone["scenes"] and joint["results"] == alone["results"]
    a, b = (json.loads((tmp_path / "both" / f"{n}_delete.json").read_text())["scenes"][0]
            for n in ("critic_delete", "critic_delete_extended"))
    assert a["reward"] == b["reward"] and a["q"] != b["q"]  # one truth, two critics
    assert main(["critic-eval", "--table", str(tmp_path / "both"), "--json"]) == 0  # what it writes, its reader reads
    written = json.loads((tmp_path / "both" / "critic_delete_delete.json").read_text())
    assert written["format"] == "clutternav-critic-eval/1"
    capsys.readouterr()
    assert main([*common, "--weights", "policies/weights/critic_delete.pt,policies/weights/nope.pt"]) == 2
    assert "nope.pt" in capsys.readouterr().err
