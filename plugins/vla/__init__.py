"""Vision-language-action backbones: the default small flow-matching policy and its demonstrations."""
