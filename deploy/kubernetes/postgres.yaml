# PostgreSQL for sweeps, as a StatefulSet with its own volume. Its password is the
# Secret "sweeper-db" (key "password"), made once and never written in a manifest:
#   kubectl create secret generic sweeper-db --from-literal=password="$(openssl rand -hex 16)"
# An external server does as well: skip this file and point SWEEPER_STORAGE in
# create-job.yaml and worker-job.yaml at it.
apiVersion: v1
kind: Service
metadata:
  name: sweeper-db
  labels: {app: sweeper-db}
spec:
  ports:
    - port: 5432
      name: postgres
  selector: {app: sweeper-db}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: sweeper-db
spec:
  serviceName: sweeper-db
  replicas: 1
  selector:
    matchLabels: {app: sweeper-db}
  template:
    metadata:
      labels: {app: sweeper-db}
    spec:
      containers:
        - name: postgres
          image: postgres:16
          # Each worker holds up to 2 connections (docs/CLUSTER.md); with
          # PostgreSQL's default of 100, workers past about 45 are refused.
          args: ["-c", "max_connections=400"]
          env:
            - {name: POSTGRES_USER, value: sweeper}
            - {name: POSTGRES_DB, value: sweeps}
            - name: POSTGRES_PASSWORD
              valueFrom:
                secretKeyRef: {name: sweeper-db, key: password}
            - {name: PGDATA, value: /var/lib/postgresql/data/pgdata}
          ports:
            - containerPort: 5432
              name: postgres
          readinessProbe:
            exec:
              command: ["pg_isready", "-U", "sweeper", "-d", "sweeps"]
            periodSeconds: 5
          resources:
            requests: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - name: data
              mountPath: /var/lib/postgresql/data
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests:
            storage: 10Gi
