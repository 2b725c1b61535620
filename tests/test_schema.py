"""The scenario schema: one source for defaults, ranges and the key reference."""

from pathlib import Path

from biobot_cosim.cosim.schema import ScenarioSettings, reference_markdown
from biobot_cosim.paths import CHECKOUT_DIR

REFERENCE = CHECKOUT_DIR / "docs" / "scenario-reference.md"


def test_the_committed_key_reference_is_current():
    # regenerate with: biobot-cosim scenario-reference -o docs/scenario-reference.md
    assert Path(REFERENCE).read_text() == reference_markdown()


def test_every_key_has_a_meaning_in_the_reference():
    text = reference_markdown()
    for section, field in ScenarioSettings.model_fields.items():
        model = field.annotation
        for key, f in getattr(model, "model_fields", {}).items():
            assert f.description, f"{section}.{key} has no description"
            assert f"`{key}" in text, f"{section}.{key} is not in the reference"
