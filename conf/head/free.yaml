# The selector chooses every coordinate, the head's too (docs/body.md).
name: free
