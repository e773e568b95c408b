"""Store contract: a run's tags, note and archived flag, and listing runs by them."""

from __future__ import annotations

import pytest
from modgait.protocol.wire import MAX_NOTE_CHARS, MAX_TAGS
from modgait.server.store import InvalidArgument, NotFound


def _ids(page):
    return [run["id"] for run in page[0]]


def test_a_new_run_has_no_labels(store, make_run):
    run = make_run()
    assert (run["tags"], run["note"], run["archived"]) == ([], "", False)


def test_labels_are_set_replaced_and_cleared(store, make_run, clock):
    run = make_run()
    clock.advance(5)
    tagged = store.label_run(run["id"], tags=["quadruped", "baseline", "quadruped"], note="first try")
    assert tagged["tags"] == ["baseline", "quadruped"]  # sorted, each once
    assert tagged["note"] == "first try" and tagged["archived"] is False
    assert tagged["updated_at"] == run["updated_at"]  # labels are not progress
    assert store.get_run(run["id"]) == tagged
    # what is not given stays
    assert store.label_run(run["id"], archived=True)["tags"] == ["baseline", "quadruped"]
    assert store.label_run(run["id"], tags=["cpg"])["tags"] == ["cpg"]  # replaced, not added
    cleared = store.label_run(run["id"], tags=[], note="", archived=False)
    assert (cleared["tags"], cleared["note"], cleared["archived"]) == ([], "", False)


def test_a_closed_run_takes_labels_too(store, make_run):
    run = make_run()
    store.update_run(run["id"], status="cancelled")
    assert store.label_run(run["id"], tags=["dead-end"], archived=True)["tags"] == ["dead-end"]


@pytest.mark.parametrize(
    "tags, note",
    [(["has space"], None), (["$where"], None), (["a.b"], None), (["x" * 41], None), ([""], None),
     ([f"t{i}" for i in range(MAX_TAGS + 1)], None), (None, "n" * (MAX_NOTE_CHARS + 1))],
)  # fmt: skip
def test_bad_labels_are_refused_and_nothing_changes(store, make_run, tags, note):
    run = store.label_run(make_run()["id"], tags=["kept"], note="kept")
    with pytest.raises(InvalidArgument):
        store.label_run(run["id"], tags=tags, note=note)
    assert store.get_run(run["id"]) == run


def test_labelling_an_unknown_run(store):
    with pytest.raises(NotFound):
        store.label_run("missing", tags=["a"])


def test_list_by_tag_pages_through_only_the_tagged_runs(store, make_run, clock):
    tagged = []
    for n in range(5):
        run = make_run()
        clock.advance(1)
        if n % 2 == 0:
            store.label_run(run["id"], tags=["keep", f"n{n}"])
            tagged.append(run["id"])
    seen, cursor = [], None
    while True:
        page, cursor = store.list_runs(tag="keep", limit=2, cursor=cursor)
        seen += [r["id"] for r in page]
        if cursor is None:
            break
    assert seen == tagged[::-1]
    assert _ids(store.list_runs(tag="n2")) == [tagged[1]]
    assert _ids(store.list_runs(tag="ke")) == []  # a tag matches whole, never a prefix


@pytest.mark.parametrize("tag", ["$ne", "a b", "{}"])
def test_a_bad_tag_filter_is_refused(store, make_run, tag):
    make_run()
    with pytest.raises(InvalidArgument):
        store.list_runs(tag=tag)


def test_archived_runs_are_left_out_only_when_asked(store, make_run, clock):
    a = make_run()
    clock.advance(1)
    b = make_run()
    store.label_run(a["id"], archived=True)
    assert _ids(store.list_runs()) == [b["id"], a["id"]]  # the store's default: every run
    assert _ids(store.list_runs(include_archived=False)) == [b["id"]]
    store.label_run(a["id"], tags=["x"])
    assert _ids(store.list_runs(tag="x", include_archived=False)) == []
    store.label_run(a["id"], archived=False)  # reversible
    assert _ids(store.list_runs(include_archived=False)) == [b["id"], a["id"]]
