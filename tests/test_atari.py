"""The two Atari pipelines on the same action sequence, no-ops disabled: how far apart their frames are."""

import numpy as np
import pytest
import torch

pytest.importorskip("ale_py")
pytest.importorskip("cv2")

from distillhub.envs.atari import BatchedAtari, make_reference_env  # noqa: E402


@pytest.mark.parametrize("game", ["Pong", "Centipede"])
def test_vector_env_matches_gymnasium_reference_frames(game, capsys):
    ref = make_reference_env(game, noop_max=0)
    fast = BatchedAtari(game, 1, noop_max=0, max_steps=1000)
    r_obs, _ = ref.reset(seed=0)
    f_obs = fast.reset(torch.Generator().manual_seed(0))[0].numpy()
    assert r_obs.shape == f_obs.shape == (4, 84, 84)
    # gymnasium zero-pads the stack at reset, ale-py repeats the first frame: compare the newest frame
    diffs = [np.abs(r_obs[-1] - f_obs[-1]).mean()]
    rng = np.random.default_rng(0)
    r_total = f_total = 0.0
    for t in range(120):
        a = int(rng.integers(ref.action_space.n))
        r_obs, r_rew, r_term, r_trunc, _ = ref.step(a)
        f_obs, f_rew, f_term, _ = fast.step(torch.tensor([a]))
        r_total += r_rew
        f_total += float(f_rew[0])
        diffs.append(np.abs(r_obs - f_obs[0].numpy()).mean())
        if r_term or bool(f_term[0]):
            break
    fast.close()
    with capsys.disabled():
        print(f"\n{game}: mean |frame difference| over {len(diffs)} steps: mean {np.mean(diffs):.5f}, max {np.max(diffs):.5f}"
              f" (pixel scale [0, 1]); rewards {r_total} vs {f_total}")
    # same emulator, same resize and max-pool: frames agree up to resampling noise, and so does the score
    assert np.mean(diffs) < 0.02
    assert r_total == f_total
