just a sentence, not a tree
