"""Layer 1: reading .pug text into an abstract syntax tree, and printing it back."""
