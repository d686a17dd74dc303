# an empty document (only a comment)
