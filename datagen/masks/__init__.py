"""The mask pipeline: stages, input checks, mask outputs, stage-result cache, previews, summary and evaluation."""
