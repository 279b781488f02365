"""synthgen.splits: --split parsing, per-index split assignment, disjoint source pools."""

import pytest

from synthgen.config import SplitsConfig
from synthgen.splits import make_pools, parse_split, partition_counts, split_of


def test_parse_split_accepts_fractions_summing_to_one():
    assert parse_split("train=0.8,val=0.1,test=0.1") == {"train": 0.8, "val": 0.1, "test": 0.1}
    assert parse_split(" a = 0.5 , b=0.5") == {"a": 0.5, "b": 0.5}


@pytest.mark.parametrize("text, message", [
    ("train=0.8,val=0.1", r"fractions sum to 0.9"),
    ("train=0.8,val", r"bad part 'val'"),
    ("train=x,val=1", r"bad part 'train=x'"),
    ("train=0,val=1", r"bad part 'train=0'"),
    ("../x=1", r"bad part"),
    ("a=0.5,a=0.5", r"split 'a' given twice"),
])
def test_parse_split_names_the_bad_part(text, message):
    with pytest.raises(ValueError, match=rf"--split .*{message}.*e\.g\. train=0\.8,val=0\.1,test=0\.1"):
        parse_split(text)


def test_split_of_depends_on_the_index_only_and_meets_the_fractions():
    fractions = {"train": 0.7, "val": 0.2, "test": 0.1}
    splits = [split_of(i, fractions) for i in range(1000)]
    for name, fraction in fractions.items():
        assert abs(splits.count(name) - 1000 * fraction) <= 3
    assert splits == [split_of(i, fractions) for i in range(1000)]
    assert {split_of(i, fractions) for i in range(10)} == set(fractions)  # even 10 images reach all three
    assert split_of(5, {}) is None


def test_partition_counts_are_exact_and_give_every_split_one():
    assert partition_counts(10, {"a": 0.8, "b": 0.1, "c": 0.1}, "x") == {"a": 8, "b": 1, "c": 1}
    assert partition_counts(3, {"a": 0.9, "b": 0.05, "c": 0.05}, "x") == {"a": 1, "b": 1, "c": 1}
    counts = partition_counts(7, {"a": 0.5, "b": 0.5}, "x")
    assert sum(counts.values()) == 7 and min(counts.values()) == 3
    with pytest.raises(ValueError, match=r"category 'trunk': 2 file\(s\) cannot be shared disjointly among 3"):
        partition_counts(2, {"a": 0.4, "b": 0.3, "c": 0.3}, "category 'trunk'")


def test_disjoint_pools_partition_every_kind_of_file():
    splits = SplitsConfig({"train": 0.6, "val": 0.4}, disjoint_sources=True)
    pools = make_pools([1, 1, 1, 2, 2, 1], ["post", "trunk"], 5, 2, splits, seed=3)
    assert set(pools) == {"train", "val"}
    for k in range(2):
        train, val = pools["train"].cutouts_by_category[k], pools["val"].cutouts_by_category[k]
        assert train and val and not set(train) & set(val)
    assert sorted(pools["train"].cutouts_by_category[0] + pools["val"].cutouts_by_category[0]) == [0, 1, 2, 5]
    assert sorted(pools["train"].backgrounds + pools["val"].backgrounds) == [0, 1, 2, 3, 4]
    assert sorted(pools["train"].distractors + pools["val"].distractors) == [0, 1]
    shared = make_pools([1, 2], ["post", "trunk"], 1, 0, SplitsConfig({"train": 0.5, "val": 0.5}), seed=3)
    assert shared["train"] == shared["val"]
    assert set(make_pools([1], ["trunk"], 1, 0, SplitsConfig(), seed=0)) == {None}
