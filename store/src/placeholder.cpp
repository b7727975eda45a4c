// replaced by the foundation work in progress
