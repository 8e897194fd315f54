# The workers: one pod per worker, each `sweeper worker` on one core, all joining
# the sweep that create-job.yaml made. Every pod exits 0 once the sweep, its
# leaderboard re-runs included, is done. A pod that dies (a node lost) is
# replaced, and the trials it held are found by their stale heartbeat and queued
# again; on deletion each worker gets SIGTERM, stops at its agents' next episode
# end and queues its trials again, within the grace period.
# Sizing as for Slurm (docs/CLUSTER.md): for a search of N trials about
# N / side-by-side workers (400 / 32 -> 13).
apiVersion: batch/v1
kind: Job
metadata:
  name: sweeper-worker
spec:
  parallelism: 13
  completions: 13
  backoffLimit: 26
  template:
    spec:
      restartPolicy: Never
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: lunar-sweeper:latest
          args: ["worker", "random_dqn", "--results", "/results"]
          env:
            - {name: SWEEPER_STORAGE, value: "postgresql://sweeper@sweeper-db:5432/sweeps"}
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef: {name: sweeper-db, key: password}
            - {name: OMP_NUM_THREADS, value: "1"}
          resources:
            requests: {cpu: "1", memory: 5Gi}
            limits: {memory: 6Gi}
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: sweeper-results}
