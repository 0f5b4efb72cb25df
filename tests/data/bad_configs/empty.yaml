# an empty document
# expect-field: <top>
