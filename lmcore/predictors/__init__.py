"""The local-minimum predictors (method.md sections 5-6)."""
