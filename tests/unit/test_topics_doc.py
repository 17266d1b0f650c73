"""docs/architecture.md lists every topic of drive_core.topics, as that module states it."""

from pathlib import Path

from drive_core.topics import markdown_table

DOC = Path(__file__).resolve().parents[2] / "docs" / "architecture.md"


def test_architecture_doc_has_the_topic_table():
    assert markdown_table() in DOC.read_text(), (
        "docs/architecture.md's topic table differs from drive_core.topics; regenerate it with "
        "`python -m drive_core.topics`")
