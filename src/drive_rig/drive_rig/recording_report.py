"""Completeness of a recording: what publishers say they sent against what was written."""

from __future__ import annotations

# Topics whose publishers cannot report their own final count exactly (the report that
# carries the count is itself a message on the topic).
UNCOUNTED = ("/diagnostics",)


def completeness(published: dict[str, int], written: dict[str, int],
                 expected_nodes=(), final_from=()) -> tuple[bool, dict]:
    """Compare per-topic counts; ``ok`` when no counted topic lost a message.

    Parameters
    ----------
    published : mapping topic name -> messages the publishers reported (sum over nodes)
    written : mapping topic name -> messages written to the bag
    expected_nodes : names of the nodes whose final counts must have arrived
    final_from : names of the nodes whose final counts did arrive

    Returns
    -------
    ok, report : bool, {"topics": {name: {"published", "written", "lost"}}, "lost_total"}
    """
    rows = {}
    lost_total = 0
    for name in sorted(set(published) | set(written)):
        pub = published.get(name)
        wr = written.get(name, 0)
        lost = None
        if pub is not None and name not in UNCOUNTED:
            lost = max(0, pub - wr)
            lost_total += lost
        rows[name] = {"published": pub, "written": wr, "lost": lost}
    missing = sorted(set(expected_nodes) - set(final_from))
    return lost_total == 0 and not missing, {"topics": rows, "lost_total": lost_total,
                                             "missing_final": missing}
