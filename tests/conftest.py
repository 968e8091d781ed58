"""Suite-wide collection order: the longest test files first.

`.ci/run` runs the suite in two pytest-xdist workers that take whole files in collection order
(`-n 2 --dist loadfile`). A file that takes minutes (the notebook's smoke training) collected late
leaves one worker running it alone at the end; started first, the other worker takes the many
short files meanwhile. Within a file, and in a plain serial run, tests keep their usual order.
"""

LONGEST_FIRST = (
    "tests/test_notebook.py",  # a smoke training + a 3-mode evaluation (~5 min on 2 cores)
    "tests/envs/test_task.py",
    "tests/wbc/test_evaluate.py",
    "tests/wbc/ppo/test_train.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {path: i for i, path in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))  # stable
