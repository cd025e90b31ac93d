outer: {count: -1, enabled: maybe}
