"""The one owner of torch's thread count."""

import pytest
import torch

from course_lib.core import threads


def test_set_count_returns_the_previous_count():
    before = torch.get_num_threads()
    assert threads.set_count(2) == before and torch.get_num_threads() == 2
    threads.set_count(before)


def test_count_restores_the_count():
    before = torch.get_num_threads()
    with threads.count(3):
        assert torch.get_num_threads() == 3
    assert torch.get_num_threads() == before


@pytest.mark.parametrize("bad", [0, -1, 2.5, "2", None, True])
def test_bad_counts_are_refused(bad):
    with pytest.raises((TypeError, ValueError), match="threads"):
        threads.set_count(bad)
