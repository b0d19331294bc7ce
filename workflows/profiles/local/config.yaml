# What `demcross reproduce` uses on one machine.
cores: 2
rerun-incomplete: true
keep-going: true
printshellcmds: false
