"""The PDDL language server (`pad lsp`): pure document and symbol modules, pygls wiring apart."""
