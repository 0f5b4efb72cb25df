# the document is a list, not a mapping
# expect-field: <top>
- A
- B
