# Where the workers write each trial's files (curves, checkpoints, TensorBoard
# runs): one volume every worker pod mounts, so `sweeper replay` and `sweeper plot`
# find them all. Scores, parameters and the plan live in PostgreSQL, not here;
# a volume that only one node can mount (ReadWriteOnce) is not enough.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: sweeper-results
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 50Gi
