"""The seeds that keep test, tuning and training scenes apart (one place for all of them).

Test cases are `jax.random.split(PRNGKey(EVAL_SEED), 500)`; tuning cases come from TUNE_SEED;
training run `i` uses seed TRAIN_SEED_OFFSET + i. The three streams never share a root key,
so no test scene is seen during tuning or training.
"""

EVAL_SEED = 20_200_101  # root seed of the fixed test cases
TUNE_SEED = 7_000_001  # root seed of the threshold-tuning (and calibration) cases
TRAIN_SEED_OFFSET = 1_000  # training seed i is TRAIN_SEED_OFFSET + i
NUM_TEST_CASES = 500  # the paper's 500 test cases per scenario
RESERVED_SEEDS = (EVAL_SEED, TUNE_SEED)


def train_seed(index: int) -> int:
    """Root seed of training run `index` (0, 1, ...); never equal to a reserved seed."""
    if index < 0:
        raise ValueError(f"train seed index = {index!r} must be >= 0")
    return TRAIN_SEED_OFFSET + int(index)
