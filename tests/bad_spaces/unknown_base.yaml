# expect: extends: no space named 'no_such_space'
extends: no_such_space
