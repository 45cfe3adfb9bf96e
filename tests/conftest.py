"""Test order: the longest files first, so that the test workers (``-n auto --dist loadfile``) end together.

Measured with ``python -m pytest --durations=50`` on the 2-core machine: these files took
about 300, 190, 170 and 130 s; the rest 70 s or less each. In collection order the longest
came last and one worker finished minutes before the other.
"""

FIRST = ("test_reproduce.py", "test_campaign.py", "test_codegen.py", "test_closedloop.py")


def pytest_collection_modifyitems(items):
    def rank(item):
        name = item.path.name
        return FIRST.index(name) if name in FIRST else len(FIRST)

    items.sort(key=rank)  # stable: within a file, and among the rest, the order stays
