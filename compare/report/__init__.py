"""What a reader sees: the paper-style figures (`figures`) and the Markdown/HTML report (`document`).

Imports: study/ and the layers below; nothing imports it but the pipeline and the command line.
"""
