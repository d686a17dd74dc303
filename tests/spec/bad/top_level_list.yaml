# the top level is a list, not a mapping
- name: tiny2
- states: {}
