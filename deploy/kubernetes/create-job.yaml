# Creates the sweep once, before any worker starts (`sweeper create`): Optuna's
# tables, both studies and the space, so that workers starting together only
# join it. Run it to completion first:
#   kubectl apply -f create-job.yaml && kubectl wait --for=condition=complete job/sweeper-create
# The image is the one built from deploy/kubernetes/Dockerfile; set the space here.
apiVersion: batch/v1
kind: Job
metadata:
  name: sweeper-create
spec:
  backoffLimit: 3
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: create
          image: lunar-sweeper:latest
          args: ["create", "random_dqn", "--results", "/results"]
          env:
            - {name: SWEEPER_STORAGE, value: "postgresql://sweeper@sweeper-db:5432/sweeps"}
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef: {name: sweeper-db, key: password}
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: sweeper-results}
