"""Data cards: ``write_card(dataset_path)`` renders a dataset's card from its manifests (and audit report).

Default output: inside a workspace ``data_cards/<dataset>.md``; elsewhere ``README.md`` in the dataset's
folder (where the Hugging Face Hub reads a dataset card).
"""

from demokit.cards.card_file import CARD_FILE, card_text, dataset_manifest, write_card
from demokit.cards.context import card_context
from demokit.cards.render import render_card

__all__ = ["CARD_FILE", "card_context", "card_text", "dataset_manifest", "render_card", "write_card"]
